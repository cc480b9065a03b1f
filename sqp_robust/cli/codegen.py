"""``sqp-robust codegen``: regenerate (or check) the generated NumPy code of models."""

from __future__ import annotations

from pathlib import Path

from sqp_robust.cli.errors import EXIT_NOT_CONVERGED, EXIT_OK, CLIError, log
from sqp_robust.cli.output import check_out, write_file, write_stdout


def codegen_model_file(args) -> int:
    from sqp_robust.compiled.usermodel import generated_source_of_file

    if args.models:
        raise CLIError("give MODEL names or --model-file, not both")
    source_path = Path(args.model_file)
    out = args.out or str(source_path.with_name(f"{source_path.stem}_generated.py"))
    if not args.check:
        check_out(args, out)
    model, source = generated_source_of_file(args.model_file)
    if out == "-" and not args.check:
        write_stdout(source)
        args.written = True
        return EXIT_OK
    try:
        current = Path(out).is_file() and Path(out).read_text(errors="replace") == source
    except OSError as exc:
        raise CLIError(f"--out: cannot read {out}: {exc.strerror or exc}") from None
    if args.check:
        log(f"{model.name}: {'current' if current else 'STALE'} ({out})")
        return EXIT_OK if current else EXIT_NOT_CONVERGED
    if not current:
        write_file(args, out, source.encode("utf-8"), "--out")
    args.written = True
    log(f"{model.name}: {'unchanged' if current else 'written'} {out}")
    return EXIT_OK


def cmd_codegen(args) -> int:
    import time

    if args.model_file:
        return codegen_model_file(args)
    if args.out:
        raise CLIError("--out is only for --model-file (built-in models are written to "
                       "models/generated/)")
    from sqp_robust.codegen import regenerate
    from sqp_robust.models import BUILTIN_MODELS

    names = args.models or sorted(BUILTIN_MODELS)
    for name in names:
        if name not in BUILTIN_MODELS:
            raise CLIError(f"unknown model {name!r} (built-in models: "
                           f"{', '.join(sorted(BUILTIN_MODELS))}; a model file of your own: "
                           "--model-file PATH)")
    stale = []
    args.pending = list(names)
    for name in names:
        start = time.perf_counter()
        current = regenerate(name, check=args.check)
        args.pending.remove(name)
        took = time.perf_counter() - start
        if args.check:
            log(f"{name}: {'current' if current else 'STALE'}")
            if not current:
                stale.append(name)
        else:
            log(f"{name}: {'unchanged' if current else 'written'} ({took:.2f} s)")
    if stale:
        log(f"stale generated code: {', '.join(stale)}; run `sqp-robust codegen`")
        return EXIT_NOT_CONVERGED
    return EXIT_OK
