"""web: the live 3D dashboard of the DDC (viser), one simulation per browser tab.

``start_dashboard(host, port, api_url)`` starts it in the background; ``ddc dashboard``
serves it alone and ``ddc serve`` beside the job API. The package imports viser only
when the app is first used, so that ``web.cli`` stays light for the ``ddc`` parser.
"""

__all__ = ["Dashboard", "start_dashboard"]


def __getattr__(name: str):
    if name in __all__:
        from . import app

        return getattr(app, name)
    raise AttributeError(f"module 'web' has no attribute {name!r}")
