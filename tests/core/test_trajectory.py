"""Trajectories: quintic moves and holds (eq. 22-23), CSV samples, and their checks."""

import numpy as np
import pytest
from pydantic import ValidationError

from ddc_core.config import SimulationConfig, TrajectoryConfig, TrajectorySegment
from ddc_core.simulation import simulate
from ddc_core.trajectory import Trajectory, read_trajectory_csv


def test_default_trajectory_is_the_guide_chain():
    ref = Trajectory(TrajectoryConfig())
    assert ref.duration_s == 38.0
    t_end_of_segment = np.cumsum([2, 4, 4, 5, 4, 3, 4, 2, 4, 3, 3])
    x, v = ref.sample(t_end_of_segment)
    np.testing.assert_allclose(
        x, [0, 0.10, 0.10, -0.08, -0.08, 0.03, 0.03, -0.03, -0.03, 0, 0], atol=1e-15
    )
    np.testing.assert_allclose(v, 0.0, atol=1e-15)
    x_after, v_after = ref.sample([40.0, 100.0])
    np.testing.assert_array_equal(x_after, 0.0)
    np.testing.assert_array_equal(v_after, 0.0)


def test_quintic_move_is_rest_to_rest_with_the_right_peak_speed():
    ref = Trajectory(
        TrajectoryConfig(
            start_m=0.02,
            segments=[
                TrajectorySegment(duration_s=1.0, target_m=0.02),
                TrajectorySegment(duration_s=4.0, target_m=0.12),
            ],
        )
    )
    t = np.linspace(0.0, 5.0, 50001)
    x, v = ref.sample(t)
    np.testing.assert_array_equal(x[t <= 1.0], 0.02)  # the hold
    assert x[-1] == pytest.approx(0.12)
    assert ref.sample(3.0)[0][0] == pytest.approx(0.07)  # symmetric about the middle
    assert np.max(v) == pytest.approx(1.875 * 0.10 / 4.0, rel=1e-6)
    # The velocity is the derivative of the position, and the acceleration starts at 0.
    np.testing.assert_allclose(np.gradient(x, t), v, atol=1e-6)
    accel = np.gradient(v, t)
    assert abs(accel[10001]) < 1e-3 and abs(accel[-1]) < 1e-3
    assert np.all(np.diff(x) >= 0)


def test_csv_trajectory_is_read_and_interpolated_through_its_samples(tmp_path):
    path = tmp_path / "ref.csv"
    path.write_text("t_s,x_m\n# a comment\n0,0\n1,0.01\n2,0.03\n3,0.03\n4,0.0\n")
    config = read_trajectory_csv(path)
    assert config.samples == [(0.0, 0.0), (1.0, 0.01), (2.0, 0.03), (3.0, 0.03), (4.0, 0.0)]
    ref = Trajectory(config)
    assert ref.duration_s == 4.0
    x, v = ref.sample([0.0, 1.0, 2.0, 2.5, 3.0, 4.0, 9.0])
    np.testing.assert_allclose(x, [0, 0.01, 0.03, 0.03, 0.03, 0, 0], atol=1e-15)
    assert v[3] == pytest.approx(0.0, abs=1e-15)  # PCHIP keeps the flat stretch flat
    assert v[-1] == 0.0
    # Shape preserving: no overshoot above the largest sample.
    assert np.max(ref.sample(np.linspace(0, 4, 4001))[0]) <= 0.03 + 1e-15


def test_closed_loop_follows_a_csv_trajectory(tmp_path):
    path = tmp_path / "ref.csv"
    t = np.arange(0.0, 6.01, 0.5)
    x = 0.04 * np.sin(np.pi * t / 6.0) ** 2
    np.savetxt(path, np.column_stack([t, x]), delimiter=",", header="t_s,x_m", comments="")
    config = SimulationConfig(trajectory=read_trajectory_csv(path))
    result = simulate(config)
    assert result.ok and result.metrics.simulated_s == pytest.approx(6.0)
    ts = result.timeseries
    on_sample = np.isin(np.round(ts["t_s"], 9), np.round(t, 9))
    np.testing.assert_allclose(ts["x_ref_m"][on_sample], x, atol=1e-12)
    assert result.metrics.e_max_mm < 5.0


def test_user_segments_drive_the_simulation():
    traj = TrajectoryConfig(
        segments=[
            TrajectorySegment(duration_s=3.0, target_m=-0.05),
            TrajectorySegment(duration_s=2.0, target_m=-0.05),
        ]
    )
    result = simulate(SimulationConfig(trajectory=traj))
    assert result.ok and result.metrics.simulated_s == pytest.approx(5.0)
    assert result.timeseries["x_ref_m"][-1] == pytest.approx(-0.05)
    assert result.timeseries["x_m"][-1] == pytest.approx(-0.05, abs=3e-3)


@pytest.mark.parametrize(
    "trajectory, named",
    [
        ({"samples": [(0, 0), (1, 0.1), (2, 0.26)]}, "leaves the stroke"),
        ({"samples": [(0, 0), (0.1, 0.1)]}, "max_velocity_m_s"),
        ({"segments": [{"duration_s": 0.2, "target_m": 0.1}]}, "max_velocity_m_s"),
        ({"start_m": -0.3, "segments": [{"duration_s": 5, "target_m": 0}]}, "leaves the stroke"),
        (
            {"segments": [{"duration_s": 400, "target_m": 0}, {"duration_s": 300, "target_m": 0}]},
            "more than the allowed 600 s",
        ),
    ],
)
def test_trajectories_are_checked_against_stroke_and_speed(trajectory, named):
    with pytest.raises(ValidationError) as info:
        SimulationConfig(trajectory=trajectory)
    assert named in str(info.value)
    assert "trajectory" in str(info.value)


def test_a_faster_trajectory_passes_when_its_bound_is_raised():
    config = SimulationConfig(trajectory={"samples": [(0, 0), (0.1, 0.1)], "max_velocity_m_s": 2.0})
    assert Trajectory(config.trajectory).duration_s == pytest.approx(0.1)


@pytest.mark.parametrize(
    "text, line, says",
    [
        ("t_s,x_m\n0,0\n1,oops\n", 3, "x_m 'oops' is not a number"),
        ("0,oops\n1,0\n", 1, "x_m 'oops' is not a number"),  # not taken for a header
        ("t_s,x_m\n0.5,0\n1,0\n", 2, "the first t_s must be 0, got 0.5"),
        ("t_s,x_m\n0,0\n1,0,0\n", 3, "expected 2 columns (t_s,x_m), the row has 3: 1,0,0"),
        ("t_s,x_m\n0,0\n1,0\n1,0\n", 4, "t_s must increase, got 1 after 1"),
        ("t_s,x_m\n0,0\ninf,0\n", 3, "t_s 'inf' is not finite"),
        ("t_s,x_m\nt,x\n", 2, "t_s 't' is not a number"),  # only one header
    ],
)
def test_bad_csv_rows_name_the_file_and_line(tmp_path, text, line, says):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(ValueError) as info:
        read_trajectory_csv(path)
    assert str(info.value) == f"{path}:{line}: {says}"


def test_csv_comments_and_blank_lines_anywhere_and_limits_by_line(tmp_path):
    path = tmp_path / "ref.csv"
    path.write_text(
        "# exported by the lab\n\n  # indented comment\nt_s, x_m\n0, 0\n\n# hold\n1,0.01\n2,0.02\n"
    )
    assert read_trajectory_csv(path).samples == [(0.0, 0.0), (1.0, 0.01), (2.0, 0.02)]
    with pytest.raises(ValueError, match=r"ref.csv:9: x_m 0.02 leaves the stroke"):
        read_trajectory_csv(path, stroke_limit_m=0.015)
    with pytest.raises(ValueError, match=r"ref.csv:8: speed 0.01 m/s from the row before"):
        read_trajectory_csv(path, max_velocity_m_s=0.005)
    path.write_text("# nothing but a header\nt_s,x_m\n")
    with pytest.raises(ValueError, match="needs at least 2 rows of t_s,x_m, found 0"):
        read_trajectory_csv(path)
