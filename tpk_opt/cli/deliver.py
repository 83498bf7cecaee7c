"""Commands that hand a table on: export (for the carrier's firmware) and report (for the design review).

Both run the gate first, or take the verdict of a check record (``--check-record``) where it matches
exactly what they are given and the check they would run (:mod:`tpk_opt.gate.record`)."""
import sys

from tpk_opt.core.errors import InputError, TableError

from ._common import (
    EXIT_OK,
    EXIT_VIOLATION,
    UsageError,
    emit,
    flag_error,
    launcher,
    output_path,
    progress,
    table_and_configuration,
    violation_lines,
    write_output,
)


def _export_configuration(args, table):
    """The pinned configuration the table is exported for (``--config``, or the embedded defaults),
    refused before any work where the table cannot be exported with it: no metadata, another
    interpolation, or (``--config`` named) another configuration. A table built for another
    configuration than the embedded defaults fails the gate the export runs (its differences listed)."""
    from tpk_opt.config.tablefile import INTERPOLATION
    from tpk_opt.gate.pinned_config import meta_differences, require_meta

    require_meta(table.meta)  # no '# meta:' line: nothing says what launcher the rows are for
    if table.meta.get("interpolation") != INTERPOLATION:  # the header applies this rule and no other
        raise TableError(f"meta.interpolation: the table assumes {table.meta.get('interpolation')!r}; the export "
                         f"applies {INTERPOLATION!r}")
    la = launcher(args)
    diffs = meta_differences(table.meta, la)
    if diffs and args.config:
        raise UsageError(f"{args.prog}: argument --config: the table was not built for {args.config!r} "
                         f"({len(diffs)} difference(s), first {diffs[0]})")
    return la


def _check_record(args):
    """The record ``--check-record`` names, read before any work (``None`` without the flag); a file
    that is not a check record is a usage error naming the flag (exit 2, nothing written)."""
    if not args.check_record:
        return None
    from tpk_opt.gate.record import read_record

    try:
        return read_record(args.check_record)
    except InputError as exc:
        raise flag_error(args, exc, {"check_record": "--check-record"}) from None


def _verdict(args, record, table, la, table_sha256, robust=False):
    """``(report, where from)``: the gate's verdict on the table, the record's where it matches exactly
    the check this command runs (:func:`tpk_opt.gate.record.mismatch`; its provenance in words), else
    :func:`~tpk_opt.gate.check.check_table`'s (``None``). Given a record, one line on stderr says which."""
    from tpk_opt.gate import record as check_record
    from tpk_opt.gate.check import check_table

    if record is not None:
        why = check_record.mismatch(record, table, table_sha256, la, robust)
        if why is None:
            print(f"{args.prog}: gate verdict from {args.check_record} ({check_record.summary(record)}) matches "
                  f"{args.file} and the configuration: the gate is not run again", file=sys.stderr)
            return check_record.report_of(record), check_record.provenance(record, args.check_record)
        print(f"{args.prog}: {args.check_record} does not match ({why}): the gate runs", file=sys.stderr)
    return check_table(table, la, progress=progress(args), robust=robust), None


def _structural_failure(args, problems):
    """Refuse a table whose structure fails the gate, in one line naming the first problem (``--json``:
    the failure object, every problem in it); exit 1, as for any table that fails the gate."""
    lines = [f"table: {p}" for p in problems]
    if args.json:
        emit(args, {"file": str(args.file), "passed": False, "written": None, "violations": lines}, "")
    more = f" (and {len(problems) - 1} more: `tpk-opt check` lists them)" if len(problems) > 1 else ""
    print(f"{args.prog}: {args.file} fails the gate ({lines[0]}{more}), found before any simulation; the export "
          "is for tables that pass: nothing written", file=sys.stderr)
    return EXIT_VIOLATION


def _gate_failure(args, report, what):
    """Say that a table fails the gate and nothing was written (``check``'s violation lines on stderr,
    or the verdict as JSON on stdout with ``--json``); the exit code 1."""
    lines = violation_lines(report)
    if args.json:
        emit(args, {"file": str(args.file), "passed": False, "written": None, "violations": lines},
             "")
    else:
        for line in lines:
            print(line, file=sys.stderr)
        print(f"{args.prog}: {args.file} fails the gate ({len(lines)} violation(s), the lines above: `tpk-opt "
              f"check` lists the same); {what} is for tables that pass: nothing written", file=sys.stderr)
    return EXIT_VIOLATION


def cmd_export(args):
    from tpk_opt.config.tablefile import read_table, validate
    from tpk_opt.deliverables import firmware, firmware_2d
    from tpk_opt.gate.pinned_config import structural_problems
    from tpk_opt.gate.record import read_digested

    out = output_path(args, "-o", args.output)
    record = _check_record(args)
    table, table_sha256 = read_digested(args.file, lambda: read_table(args.file))
    la = _export_configuration(args, table)
    rows = validate(table, la)
    problems = structural_problems(table, rows, la)
    if problems:  # the rows are not the grid they declare, or meta is not the configuration's: no gate needed
        return _structural_failure(args, problems)
    if "air_temperature_k" in rows[0]:  # a depth x air temperature grid: tpk_motor_steps_2d
        grid = firmware_2d.integer_grid(rows)
        what = f"{len(grid[0])} x {len(grid[1])} grid"
        header, as_json, test = firmware_2d.c_header_2d, firmware_2d.json_export_2d, firmware_2d.self_test_2d
    else:
        grid = firmware.integer_rows(rows)
        what = f"{len(grid[0])} rows"
        header, as_json, test = firmware.c_header, firmware.json_export, firmware.self_test
        if args.self_test:  # before anything is written or allocated
            try:
                firmware.check_self_test_size(grid[0])
            except InputError as exc:
                raise UsageError(f"{args.prog}: argument --self-test: {str(exc).split(': ', 1)[1]}") from None
    # the gate, before anything is written: no table that fails it reaches the carrier
    report, _ = _verdict(args, record, table, la, table_sha256)
    if not report.passed:
        return _gate_failure(args, report, "the export")
    limits = firmware.pinned_limits(la)  # the configuration's, never the table's meta.limits
    text = (header if args.format == "c" else as_json)(table.meta, *grid, limits=limits)
    message = None
    if args.self_test:  # before anything is written: a header that differs from the rule is not written
        ok, message = test(text if args.format == "c" else header(table.meta, *grid, limits=limits), *grid)
        if ok is False:
            emit(args, {"file": None, "format": args.format, "self_test": {"passed": False, "message": message}},
                 message)
            return EXIT_VIOLATION
    if out is not None:
        write_output(args, out, text, f"{what} ({args.format})")
    if args.json:  # JSON on stdout, always: the export's text in it when no -o names a file
        emit(args, {"file": None if out is None else str(out), "format": args.format, "what": what,
                    "self_test": None if message is None else {"passed": True, "message": message},
                    **({"text": text} if out is None and not args.self_test else {})}, "")
        return EXIT_OK
    if out is None and not args.self_test:
        sys.stdout.write(text)
    if message is not None:
        print(message)
    return EXIT_OK


def cmd_report(args):
    from tpk_opt.cli.tables import configured_coverage
    from tpk_opt.deliverables.report import report_html
    from tpk_opt.gate.record import read_digested

    out = output_path(args, "-o", args.output)
    record = _check_record(args)
    (table, la, source), table_sha256 = read_digested(args.file, lambda: table_and_configuration(args))
    check, verdict_from = _verdict(args, record, table, la, table_sha256, args.robust)
    if not check.passed and not args.write_failing:
        return _gate_failure(args, check, "the report (--write-failing writes one that says FAIL)")
    text = report_html(table, la, check, source, str(args.file), verdict_from)
    write_output(args, out, text, "the report")
    coverage = None if getattr(args, "trust_table_config", False) else configured_coverage(args, table, la)
    note = f"note: {coverage['text']}\n" if coverage is not None and not coverage["covered"] else ""
    emit(args, {"report": str(out), "passed": check.passed, "n_violations": len(check.violations()),
                "check_record": None if verdict_from is None else str(args.check_record),
                **({"configured_range": coverage} if coverage else {})},
         f"{note}report {out}: check {'PASS' if check.passed else 'FAIL'}")
    return EXIT_OK if check.passed else EXIT_VIOLATION
