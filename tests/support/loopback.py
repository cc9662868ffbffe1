"""One HTTP client for the tests' calls to the servers they start on loopback.

``httpx.get`` and its siblings build a new client for every call, and with it a TLS
context: tens of milliseconds of CPU, paid again on every round of a polling loop.
This client is built once per process; httpx clients may be shared between threads.
A request that must arrive on a new connection, as a new client's does, sends
``Connection: close`` (:data:`NEW_CONNECTION`).
"""

import httpx

__all__ = ["NEW_CONNECTION", "loopback"]

loopback = httpx.Client(timeout=30.0)

NEW_CONNECTION = {"Connection": "close"}
