"""The live view's listen address, ``[HOST:]PORT``: parsed for the configuration
(``[live] listen``) and for the server (:mod:`device.live`), which both take it from here.
"""

from __future__ import annotations

import ipaddress

_LISTEN_EXPECTED = "[HOST:]PORT, e.g. 8765, 127.0.0.1:8765 or [::1]:8765 (port 0-65535)"


def parse_listen(text: str) -> str:
    """``"8765"`` -> ``"127.0.0.1:8765"``; ``"HOST:PORT"`` and ``"[V6]:PORT"`` kept as given.

    Raises
    ------
    ValueError
        Not ``[HOST:]PORT`` (the text says what is expected).
    """
    host, port = split_listen(text)
    return f"[{host}]:{port}" if ":" in host else f"{host}:{port}"


def split_listen(text: str) -> tuple[str, int]:
    """``(host, port)`` of ``[HOST:]PORT`` (host ``127.0.0.1`` when not given)."""
    text = text.strip()
    host, sep, port_text = text.rpartition(":")
    if not sep:
        host = "127.0.0.1"
    elif ":" in host:  # IPv6: only in brackets, else its last group would read as the port
        if not (host.startswith("[") and host.endswith("]")):
            raise ValueError(_LISTEN_EXPECTED)
        host = host[1:-1]
    if not host or not port_text.isdigit():
        raise ValueError(_LISTEN_EXPECTED)
    port = int(port_text)
    if port > 65535:
        raise ValueError(_LISTEN_EXPECTED)
    return host, port


def is_loopback(host: str) -> bool:
    """True for ``localhost``, ``127.0.0.0/8`` and ``::1``."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False
