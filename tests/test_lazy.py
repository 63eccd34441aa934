"""Faces whose names are imported on first use (:mod:`saddlectl.lazy`)."""

import types

import pytest

from saddlectl.lazy import lazy_exports, typed_imports

FACE = '''
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from saddlectl.frames import FRAMES, rotation
    from saddlectl.errors import ConfigError as Refused
    import saddlectl.drive

if not TYPE_CHECKING:
    from saddlectl.lazy import lazy_exports
'''


def test_typed_imports_read_the_type_checking_block():
    assert typed_imports(FACE) == {"FRAMES": "saddlectl.frames", "rotation": "saddlectl.frames",
                                   "Refused": "saddlectl.errors:ConfigError"}


def test_a_face_serves_its_typed_imports_on_first_use(tmp_path):
    (tmp_path / "face.py").write_text(FACE)
    module = types.ModuleType("face")
    module.__file__ = str(tmp_path / "face.py")
    getattr_, dir_ = lazy_exports("face", vars(module))
    from saddlectl.errors import ConfigError
    from saddlectl.frames import FRAMES

    assert getattr_("Refused") is ConfigError and getattr_("FRAMES") is FRAMES
    assert vars(module)["FRAMES"] is FRAMES  # cached: the next access needs no __getattr__
    assert {"FRAMES", "rotation", "Refused"} <= set(dir_())
    assert module._WHERE["rotation"] == "saddlectl.frames"
    with pytest.raises(AttributeError, match="module 'face' has no attribute 'drive'"):
        getattr_("drive")


def test_an_explicit_table_still_works():
    namespace: dict = {}
    getattr_, _ = lazy_exports("face", {"rotation": "saddlectl.frames"}, namespace)
    from saddlectl.frames import rotation

    assert getattr_("rotation") is rotation and namespace["_WHERE"] == {"rotation": "saddlectl.frames"}
