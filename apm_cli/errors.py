"""Exception types of the library; the CLI maps them to exit codes."""


class ApmError(Exception):
    """Base class of every error the library raises on purpose."""

    exit_code = 1


class InputError(ApmError):
    """Bad input: a config, a table, an argument. The CLI exits with 2."""

    exit_code = 2


class ConfigError(InputError):
    """A case or profile file that does not validate; one message per problem."""

    def __init__(self, problems: list[str]):
        self.problems = list(problems)
        super().__init__("\n".join(self.problems))


class RangeError(InputError):
    """A model evaluated outside the range it was fitted on."""


class FitError(ApmError):
    """A fit that failed or cannot be trusted (e.g. a coefficient at its bound)."""

    exit_code = 2


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised by the CLI's handler so that clean-up runs as for Ctrl-C."""


def _mend(exc: UnicodeError):
    """Encode error handler: a surrogate escape (a path's undecodable byte under a C or
    POSIX locale) goes out as the byte it was, anything else as a backslash escape."""
    import codecs

    if isinstance(exc, UnicodeEncodeError):
        text = exc.object[exc.start:exc.end]
        if all(0xDC80 <= ord(c) <= 0xDCFF for c in text):
            return bytes(ord(c) - 0xDC00 for c in text), exc.end
        return codecs.backslashreplace_errors(exc)
    raise exc


def mend_streams() -> None:
    """Print non-ASCII paths as their bytes under ``LC_ALL=C`` (Python then decodes them to
    surrogate escapes, and stderr would show ``\\udcc3\\udca9`` for an e-acute)."""
    import codecs
    import sys

    codecs.register_error("apm-mend", _mend)
    for stream in (sys.stdout, sys.stderr):
        if hasattr(stream, "reconfigure") and (stream.encoding or "").lower() not in (
                "utf-8", "utf8"):
            stream.reconfigure(errors="apm-mend")
