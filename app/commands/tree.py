"""``handover tree show|check|export``: behaviour trees as BehaviorTree.CPP v4 XML files."""

from __future__ import annotations

from pathlib import Path

from app.errors import BadInput

FORMATS = ("xml", "dot", "svg")


def register(sub) -> None:
    p = sub.add_parser("tree", help="show, check and export behaviour tree files (XML)")
    tree = p.add_subparsers(dest="tree_command", metavar="COMMAND", parser_class=type(p))
    s = tree.add_parser("show", help="draw a tree as text: names, types, memory, ports")
    s.add_argument("file", nargs="?", metavar="FILE", help="a tree file (default: the product's)")
    s.set_defaults(func=run_show)
    c = tree.add_parser("check", help="check a tree file: exit 0 clean, 1 with findings, "
                        "2 for a file that is no tree")
    c.add_argument("file", metavar="FILE", help="a tree file")
    c.set_defaults(func=run_check)
    e = tree.add_parser("export", help="write a tree as XML, graphviz dot or SVG")
    e.add_argument("file", nargs="?", metavar="FILE", help="a tree file (default: the product's)")
    e.add_argument("--format", choices=FORMATS, default="xml", help="default xml")
    e.add_argument("--out", metavar="FILE", default=None, help="write here (default: stdout)")
    e.set_defaults(func=run_export)


def tree_file(path: str | None, prog: str) -> Path | None:
    """``--tree FILE`` of run and console: the file, read and checked before anything starts
    (None: the product's tree); a file that is no tree or that the checker refuses is bad
    input."""
    from trees import TreeFileError, read_checked

    if path is None:
        return None
    try:
        read_checked(path)
    except TreeFileError as exc:
        raise BadInput(str(exc), prog=prog) from None
    return Path(path)


def _apply(args, what):
    """``what(document)`` for the file the command names (the product's tree by default); a
    file that is no tree is bad input: one line, exit 2."""
    from trees import PRODUCT_TREE
    from trees.document import TreeFileError, read

    path = args.file or PRODUCT_TREE
    try:
        doc = read(path)
        return what(doc)
    except TreeFileError as exc:
        message = str(exc) if str(exc).startswith(f"{path}: ") else f"{path}: {exc}"
        raise BadInput(message, prog=f"handover tree {args.tree_command}") from None


def run_show(args) -> int:
    from trees.render import show

    print(_apply(args, show), end="")
    return 0


def run_check(args) -> int:
    from trees.check import check

    findings = _apply(args, check)
    for finding in findings:
        print(f"{args.file}: {finding}")
    if not findings:
        print(f"{args.file}: ok")
    return 1 if findings else 0


def run_export(args) -> int:
    from trees.document import to_xml
    from trees.render import dot, svg

    text = _apply(args, {"xml": to_xml, "dot": dot, "svg": svg}[args.format])
    if args.out is None:
        print(text, end="")
        return 0
    try:
        Path(args.out).write_text(text)
    except OSError as exc:
        raise BadInput(f"--out {args.out}: {exc.strerror or exc}",
                       prog="handover tree export") from None
    return 0
