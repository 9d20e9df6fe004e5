"""TOML input files (scenarios, sweep specs): read and parsed, or refused with one message about what they are.

Light on purpose (no numpy): a command reads its file before it loads the models, so a file that is missing
or not TOML is refused at once."""
from __future__ import annotations

import sys
from pathlib import Path

from .errors import ConfigurationError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


def read_toml(path, what: str) -> dict:
    """The parsed TOML file ``path``; a missing file or a syntax error is a ConfigurationError about ``what``."""
    path = Path(path)
    if path.is_dir():
        raise ConfigurationError(f"{what} file {str(path)!r} is a directory, not a TOML file", what)
    if not path.is_file():
        raise ConfigurationError(f"{what} file {str(path)!r} does not exist", what)
    try:
        return tomllib.loads(path.read_bytes().decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise ConfigurationError(f"{path.name} is not UTF-8 text (TOML files are UTF-8): byte "
                                 f"0x{exc.object[exc.start]:02x} at offset {exc.start}", what) from None
    except OSError as exc:
        raise ConfigurationError(f"cannot read {what} file {str(path)!r}: {exc.strerror}", what) from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigurationError(f"{path.name} is not valid TOML: {exc}", what) from None
