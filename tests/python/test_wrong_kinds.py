"""Every keyword option of the public laws and configurations, given a value of the wrong
kind (NaN, inf, a negative, zero, a flag, a string, None, a list, a huge number): refused
with a ValueError that names the option, or taken with finite results. Never a TypeError,
an AttributeError or an OpenCV error from inside, and never a NaN velocity."""

import dataclasses
import inspect

import mivs
import numpy as np
import pytest
from mivs.global_search import GlobalSearch
from mivs.navigation import NavigationConfig
from mivs.servo import Safety, StopRule
from mivs.sim import PlanarScene, fronto_parallel_pose
from mivs.sweep import SweepConfig
from mivs.tasks import TaskConfig, check_task
from mivs.textures import load_texture

WRONG = (float("nan"), float("inf"), -1.0, 0.0, True, np.True_, "x", "2", None, [1, 2], (1, 2, 3), 1e9)
#: What the errors of these options name: the coarse levels' bins are MIServo's bins; an intensity
#: range (lo, hi) of the right kind can leave the mapped reference blank, which is refused as such.
NAMED_AS = {"coarse_bins": ("bins",), "intensity_range": ("intensity_range", "reference: too little texture")}


@pytest.fixture(scope="module")
def reference():
    camera = mivs.CameraIntrinsics.from_fovy(60.0, 80, 60)
    scene = PlanarScene(load_texture("coffee"), 2.4, camera, size=(80, 60))
    return scene.render(fronto_parallel_pose(1.0)), camera


def _built(make, target, base=None):
    """For each keyword option of ``target`` and each WRONG value (None only where it is not the
    default): (option, value, what ``make(**base, option=value)`` built), or nothing where it was
    refused with a ValueError that names the option."""
    params = inspect.signature(target).parameters.values()
    options = [(p.name, p.default) for p in params if p.default is not inspect.Parameter.empty] \
        if not dataclasses.is_dataclass(target) else [(f.name, f.default) for f in dataclasses.fields(target)]
    for name, default in options:
        for value in WRONG:
            if value is None and default is None:
                continue
            try:
                yield name, value, make(**{**(base or {}), name: value})
                continue
            except ValueError as exc:
                message = str(exc)
            assert any(n in message for n in NAMED_AS.get(name, (name,))), f"{name}={value!r}: not named in: {message}"


@pytest.mark.parametrize("law", ["MIServo", "CoarseToFineServo", "PhotometricServo"])
def test_a_law_refuses_an_option_of_the_wrong_kind_by_name_or_moves_finitely(reference, law):
    image, camera = reference
    cls = getattr(mivs, law)
    for name, value, servo in _built(lambda **kw: cls(image, camera, **kw), cls):
        v = servo.velocity(image)
        assert np.isfinite(v).all(), f"{law}({name}={value!r}) gave the velocity {v}"


def test_the_global_law_refuses_an_option_of_the_wrong_kind_by_name(reference):
    image, camera = reference  # built only: its first velocity runs the global search
    for _ in _built(lambda **kw: mivs.GlobalMIServo(image, camera, **kw), mivs.GlobalMIServo):
        pass


@pytest.mark.parametrize("renderer", ["planar", "mujoco"])
def test_a_scene_refuses_an_option_of_the_wrong_kind_by_name_or_renders(reference, renderer):
    from mivs.sim import GantryScene

    camera, texture = reference[1], load_texture("camera")
    if renderer == "planar":
        cls, make = PlanarScene, lambda **kw: PlanarScene(texture, 2.4, camera, **kw)
    else:
        cls, make = GantryScene, lambda **kw: GantryScene(texture, **kw)
    for name, value, scene in _built(make, cls, base={"size": (80, 60)}):
        try:
            if renderer == "planar":
                image = scene.render(fronto_parallel_pose(1.0))
            else:
                scene.set_pose(fronto_parallel_pose(1.0))
                image = scene.render()
        finally:
            if renderer == "mujoco":
                scene.close()
        assert np.isfinite(image).all() and image.shape == scene.size[::-1], (name, value)


@pytest.mark.parametrize(("cls", "check"), [
    (TaskConfig, check_task), (SweepConfig, SweepConfig.validate), (NavigationConfig, NavigationConfig.validate),
    (GlobalSearch, None), (StopRule, None), (Safety, None),
])
def test_a_configuration_refuses_a_setting_of_the_wrong_kind_by_name(cls, check):
    def make(**kw):
        cfg = cls(**kw)
        return check(cfg) if check is not None else cfg

    for _ in _built(make, cls):
        pass
