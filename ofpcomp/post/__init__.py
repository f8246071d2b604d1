"""Post-processors: controller joint values -> robot program text, and back (FANUC LS, KUKA KRL, ABB
RAPID, CSV) behind one registry.
"""

from ofpcomp._lazy import exports

__getattr__, __dir__, __all__ = exports(__name__, {
    "ATTR_KEYS": "_fanuc_ls",
    "COMMENT_PATTERN": "_common",
    "FORMATS": "_registry",
    "NAME_MAX_LEN": "_common",
    "NAME_PATTERNS": "_common",
    "PostFormat": "_registry",
    "ProgramSpec": "_program",
    "RIGID_TOL": "_program",
    "ReadProgram": "_program",
    "RowArray": "_program",
    "WrittenProgram": "_program",
    "check_rigid": "_program",
    "chunk_bounds": "_common",
    "fit_name": "_common",
    "fixed_strings": "_common",
    "fixed_values": "_common",
    "format_fixed": "_common",
    "format_for_path": "_registry",
    "get_format": "_registry",
    "lint": "_fanuc_ls",
    "parse_fixed": "_common",
    "program_file": "_registry",
    "part_names": "_common",
    "read_program": "_registry",
    "render_records": "_common",
    "round_fixed": "_common",
    "sanitize_comment": "_common",
    "sanitize_name": "_common",
    "split_text": "_common",
    "write_program": "_registry",
})
