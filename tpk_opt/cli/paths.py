"""The files a command reads and writes, and the one rule between them: no output is an input.

A flag that names a file is declared with ``action=Reads`` or ``action=Writes`` (``WritesInto`` for
a directory the command writes files into, ``--plot DIR``); parsing records which of them were
given. :func:`refuse_overwrites`, which :func:`tpk_opt.cli.main` runs after parsing and before any
command starts, refuses an output that is the same file as an input (the table, ``--config``, the
valve characteristic the configuration names, ``--data``, ``--candidates``, ``--check-record``) or
as another output of the command. Files are compared as :func:`os.path.samefile` compares them
(device and inode, symlinks and hard links resolved); a file that does not exist yet by its path
with every symlink resolved (two outputs given one new file, or one through a symlinked directory).
"""
import argparse
import os

from ._common import UsageError

#: The namespace attribute that records the file flags given: ``{dest: (name, kind)}``.
GIVEN = "file_flags"


class _File(argparse._StoreAction):
    """A flag (or positional) whose value names a file; ``label`` names it in messages (default its
    first option string)."""

    #: What the command does with the file (``"reads"``, ``"writes"``; the subclasses').
    kind: str | None = None

    def __init__(self, option_strings, dest, label=None, **kwargs):
        super().__init__(option_strings, dest, **kwargs)
        self.label = label or (option_strings[0] if option_strings else dest)

    def __call__(self, parser, namespace, values, option_string=None):
        setattr(namespace, self.dest, values)
        vars(namespace).setdefault(GIVEN, {})[self.dest] = (self.label, self.kind)


class Reads(_File):
    """A file the command reads."""

    kind = "reads"


class Writes(_File):
    """A file the command writes."""

    kind = "writes"


class WritesInto(Writes):
    """A directory the command writes PNG files into (``--plot DIR``)."""

    kind = "writes into"


def _identity(path):
    """What ``path`` names: ``(device, inode)`` of an existing file, else the path with every symlink
    resolved; ``None`` for a name that names nothing (empty, a NUL byte: the command refuses it)."""
    if not str(path).strip():
        return None
    try:
        st = os.stat(path)
        return st.st_dev, st.st_ino
    except (OSError, ValueError):
        pass
    try:
        return os.path.realpath(path)
    except ValueError:
        return None


def _valve_characteristic(args):
    """The measured valve characteristic ``--config`` names (resolved as the configuration reads it),
    or ``None`` (geometric, no ``--config``, or a configuration the command will refuse itself)."""
    from tpk_opt.config.params import Launcher
    from tpk_opt.core.errors import TpkError

    if not getattr(args, "config", None):
        return None
    try:
        characteristic = Launcher.from_toml(args.config).characteristic
    except TpkError:
        return None
    return None if characteristic == "geometric" else characteristic


def _files(args):
    """``(inputs, outputs)`` of the command, each a list of ``(name, value, kind)`` in the order given."""
    inputs, outputs = [], []
    for dest, (name, kind) in getattr(args, GIVEN, {}).items():
        value = getattr(args, dest, None)
        if value is not None:
            (inputs if kind == "reads" else outputs).append((name, value, kind))
    if outputs:
        valve = _valve_characteristic(args)
        if valve is not None:
            inputs.append(("--config's [valve] characteristic", valve, "reads"))
    return inputs, outputs


def refuse_overwrites(args):
    """A :class:`~tpk_opt.cli._common.UsageError` (one line, exit 2) where an output of the command is
    the same file as one of its inputs or as an earlier output, or where ``--plot DIR`` would write
    its PNG files over one of them, or where a file's name ends in a separator (a directory): checked before
    any work, so nothing is computed or written."""
    inputs, outputs = _files(args)
    for i, (name, value, kind) in enumerate(outputs):
        if kind == Writes.kind and str(value).endswith(tuple(s for s in (os.sep, os.altsep) if s)):
            raise UsageError(f"{args.prog}: argument {name}: {str(value)!r} ends in a separator: it names a "
                             "directory, and the command writes a file (give the file's name)")
        here = _identity(value)
        if here is None:
            continue
        for other, other_value, _ in inputs + outputs[:i]:
            if _identity(other_value) == here:
                raise UsageError(f"{args.prog}: argument {name}: {str(value)!r} is the same file as {other} "
                                 f"{str(other_value)!r}")
        if kind == WritesInto.kind:
            for other, other_value, _ in inputs + outputs[:i] + outputs[i + 1:]:
                if (str(other_value).lower().endswith(".png")
                        and _identity(os.path.dirname(os.path.realpath(other_value))) == here):
                    raise UsageError(f"{args.prog}: argument {name}: {str(value)!r} gets the figures as PNG "
                                     f"files, and {other} {str(other_value)!r} is in it")
