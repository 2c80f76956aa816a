"""The live view's listening address: ``HOST:PORT``, ``[IPV6]:PORT``, ``:PORT`` or ``PORT``.

Without a host it is loopback only: the page shows where the aircraft is and
has no authentication, so another interface must be asked for by name.
"""

from __future__ import annotations

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8321


class AddressError(ValueError):
    """A live view address that is not ``HOST:PORT``, ``:PORT`` or ``PORT``."""


def parse_address(text: str, default_host: str = DEFAULT_HOST) -> tuple[str, int]:
    """``text`` -> (host, port); port 0 asks for any free one."""
    text = text.strip()
    host, sep, port_text = text.rpartition(":")
    if not sep:
        host, port_text = "", text
    if host.count(":") and not host.startswith("["):
        raise AddressError(f"{text!r}: write an IPv6 host in brackets, [::1]:PORT")
    host = host.strip("[]") or default_host
    try:
        port = int(port_text)
    except ValueError:
        raise AddressError(f"{text!r}: expected HOST:PORT, :PORT or PORT") from None
    if not 0 <= port <= 65535:
        raise AddressError(f"{text!r}: port must be in 0..65535")
    return host, port


__all__ = ["DEFAULT_HOST", "DEFAULT_PORT", "AddressError", "parse_address"]
