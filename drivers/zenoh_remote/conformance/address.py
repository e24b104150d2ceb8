"""Where the bridge under test listens: a ``zenoh://`` URL, parsed as ``--driver`` parses it."""

from __future__ import annotations

from lfp_baxter.core.driver_spec import ZenohSpec, parse_driver_spec

_EXPECTED = "expected zenoh://HOST:PORT[/ROBOT_ID][?config=FILE]"


def parse_bridge_url(url: str) -> ZenohSpec:
    """The ``ZenohSpec`` of ``zenoh://HOST:PORT[/ROBOT_ID][?config=FILE]`` (robot id ``baxter``
    by default, as ``--driver``); ValueError starting "bad bridge URL" and saying what is wrong,
    for any other spec too."""
    if not isinstance(url, str) or not url.startswith("zenoh://"):
        raise ValueError(f"bad bridge URL {url!r}: {_EXPECTED}")
    try:
        spec = parse_driver_spec(url)
    except ValueError as error:
        reason = str(error).removeprefix(f"bad driver {url!r}: ")
        raise ValueError(f"bad bridge URL {url!r}: {reason}") from None
    if not isinstance(spec, ZenohSpec):  # a zenoh:// string always parses to one
        raise ValueError(f"bad bridge URL {url!r}: {_EXPECTED}")
    return spec
