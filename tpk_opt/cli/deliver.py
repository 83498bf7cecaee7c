"""Commands that hand a table on: export (for the carrier's firmware) and report (for the design review)."""
import sys

from ._common import (
    EXIT_OK,
    EXIT_VIOLATION,
    emit,
    launcher,
    output_path,
    progress,
    table_and_configuration,
    write_text,
)


def cmd_export(args):
    from .. import firmware
    from ..tablefile import read_table, validate

    out = output_path(args, "-o", args.output)
    table = read_table(args.file)
    rows = validate(table, launcher(args))
    depths, steps = firmware.integer_rows(rows)
    text = (firmware.c_header if args.format == "c" else firmware.json_export)(table.meta, depths, steps)
    if out is not None:
        write_text(args, out, text, f"{len(depths)} rows ({args.format})")
    elif not args.self_test:
        sys.stdout.write(text)
    if args.self_test:
        header = text if args.format == "c" else firmware.c_header(table.meta, depths, steps)
        ok, message = firmware.self_test(header, depths, steps)
        print(message)
        if ok is False:
            return EXIT_VIOLATION
    return EXIT_OK


def cmd_report(args):
    from ..check import check_table
    from ..report import report_html

    out = output_path(args, "-o", args.output)
    table, la, source = table_and_configuration(args)
    check = check_table(table, la, progress=progress(args), robust=args.robust)
    text = report_html(table, la, check, source, str(args.file))
    write_text(args, out, text, "the report")
    emit(args, {"report": str(out), "passed": check.passed, "n_violations": len(check.violations())},
         f"report {out}: check {'PASS' if check.passed else 'FAIL'}")
    return EXIT_OK if check.passed else EXIT_VIOLATION
