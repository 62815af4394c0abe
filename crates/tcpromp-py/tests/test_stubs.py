"""The type stubs describe the module: the same public names, classes with the same members."""
import ast
import pathlib

import tcpromp
from tcpromp import _tcpromp

STUB = pathlib.Path(tcpromp.__file__).with_name("_tcpromp.pyi")


def stub_tree():
    return ast.parse(STUB.read_text())


def test_py_typed_and_stub_installed():
    assert STUB.is_file()
    assert STUB.with_name("py.typed").is_file()


def test_stub_names_match_module():
    tree = stub_tree()
    stub_names = {n.name for n in tree.body if isinstance(n, (ast.FunctionDef, ast.ClassDef))}
    module_names = {n for n in dir(_tcpromp) if not n.startswith("_")}
    assert stub_names == module_names
    assert set(tcpromp.__all__) - {"__version__"} == module_names


def test_stub_class_members_exist():
    for node in stub_tree().body:
        if isinstance(node, ast.ClassDef):
            cls = getattr(_tcpromp, node.name)
            for item in node.body:
                if isinstance(item, ast.FunctionDef) and item.name != "__init__":
                    assert hasattr(cls, item.name), f"{node.name}.{item.name}"
            members = {i.name for i in node.body if isinstance(i, ast.FunctionDef)}
            public = {m for m in vars(cls) if not m.startswith("_")}
            assert public <= members, f"{node.name}: not in the stub: {public - members}"


def test_a_panic_is_a_runtime_error_not_an_abort():
    import pytest

    with pytest.raises(RuntimeError, match="internal error in tcpromp.*deliberate panic"):
        _tcpromp._panic_for_tests()
    # The interpreter and the module still work afterwards.
    assert tcpromp.Robot.xarm7().n_dofs == 7
