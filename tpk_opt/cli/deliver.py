"""Commands that hand a table on: export (for the carrier's firmware) and report (for the design review)."""
import sys
import warnings

from tpk_opt.core.errors import InputError, TableError

from ._common import (
    EXIT_OK,
    EXIT_VIOLATION,
    UsageError,
    emit,
    launcher,
    output_path,
    progress,
    table_and_configuration,
    write_output,
)


def _export_configuration(args, table):
    """The launcher the rows are validated against; a table built for another configuration is
    refused when ``--config`` names one, and said (a warning) when the embedded defaults stand in."""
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
    if diffs:
        warnings.warn(f"the table was not built for the embedded defaults ({len(diffs)} difference(s), first "
                      f"{diffs[0]}); the export carries the table's own configuration digest (give --config to "
                      "pin the configuration it must match)", stacklevel=2)
    return la


def cmd_export(args):
    from tpk_opt.config.tablefile import read_table, validate
    from tpk_opt.deliverables import firmware

    out = output_path(args, "-o", args.output)
    table = read_table(args.file)
    rows = validate(table, _export_configuration(args, table))
    if "air_temperature_k" in rows[0]:
        return _export_2d(args, table, rows, out)
    depths, steps = firmware.integer_rows(rows)
    if args.self_test:  # before anything is written or allocated
        try:
            firmware.check_self_test_size(depths)
        except InputError as exc:
            raise UsageError(f"{args.prog}: argument --self-test: {str(exc).split(': ', 1)[1]}") from None
    text = (firmware.c_header if args.format == "c" else firmware.json_export)(table.meta, depths, steps)
    if out is not None:
        write_output(args, out, text, f"{len(depths)} rows ({args.format})")
    elif not args.self_test:
        sys.stdout.write(text)
    if args.self_test:
        header = text if args.format == "c" else firmware.c_header(table.meta, depths, steps)
        ok, message = firmware.self_test(header, depths, steps)
        print(message)
        if ok is False:
            return EXIT_VIOLATION
    return EXIT_OK


def _export_2d(args, table, rows, out):
    """``export`` of a depth x air temperature table: ``tpk_motor_steps_2d`` in the header, the grid in JSON."""
    from tpk_opt.deliverables import firmware_2d

    depths, temps, steps = firmware_2d.integer_grid(rows)
    export = firmware_2d.c_header_2d if args.format == "c" else firmware_2d.json_export_2d
    text = export(table.meta, depths, temps, steps)
    if out is not None:
        write_output(args, out, text, f"{len(depths)} x {len(temps)} grid ({args.format})")
    elif not args.self_test:
        sys.stdout.write(text)
    if args.self_test:
        header = text if args.format == "c" else firmware_2d.c_header_2d(table.meta, depths, temps, steps)
        ok, message = firmware_2d.self_test_2d(header, depths, temps, steps)
        print(message)
        if ok is False:
            return EXIT_VIOLATION
    return EXIT_OK


def cmd_report(args):
    from tpk_opt.deliverables.report import report_html
    from tpk_opt.gate.check import check_table

    out = output_path(args, "-o", args.output)
    table, la, source = table_and_configuration(args)
    check = check_table(table, la, progress=progress(args), robust=args.robust)
    text = report_html(table, la, check, source, str(args.file))
    write_output(args, out, text, "the report")
    emit(args, {"report": str(out), "passed": check.passed, "n_violations": len(check.violations())},
         f"report {out}: check {'PASS' if check.passed else 'FAIL'}")
    return EXIT_OK if check.passed else EXIT_VIOLATION
