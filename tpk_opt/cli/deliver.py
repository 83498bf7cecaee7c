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
    from tpk_opt.deliverables import firmware, firmware_2d

    out = output_path(args, "-o", args.output)
    table = read_table(args.file)
    rows = validate(table, _export_configuration(args, table))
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
    text = (header if args.format == "c" else as_json)(table.meta, *grid)
    if out is not None:
        write_output(args, out, text, f"{what} ({args.format})")
    elif not args.self_test:
        sys.stdout.write(text)
    if args.self_test:
        ok, message = test(text if args.format == "c" else header(table.meta, *grid), *grid)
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
