"""Defaults shared by the app and its command line (kept free of heavy imports)."""

__all__ = ["DEFAULT_MAX_SESSIONS", "DEFAULT_PORT", "DEFAULT_HOST", "DEFAULT_IDLE_TIMEOUT_S"]

DEFAULT_MAX_SESSIONS = 16
DEFAULT_PORT = 8080
DEFAULT_HOST = "127.0.0.1"
DEFAULT_IDLE_TIMEOUT_S = 900.0
