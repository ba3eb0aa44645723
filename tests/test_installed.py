"""The suite must exercise the installed package, not the source tree."""
import pathlib

import fantrack


def test_imported_from_installed_package(repo_root):
    where = pathlib.Path(fantrack.__file__).resolve()
    assert repo_root / "src" not in where.parents, f"fantrack imported from the source tree: {where}"


def test_compiled_kernel_is_an_extension_module():
    from fantrack import _ncc
    assert pathlib.Path(_ncc.__file__).suffix in (".so", ".pyd")
