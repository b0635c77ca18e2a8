"""The EGL plugin's smaller shadow map (viewil_sim.egl_shadow): found safely or not at all, shadows still cast."""

import ctypes
import warnings

import numpy as np
import pytest
from viewil_sim import PandaWorld, human, renderer
from viewil_sim.egl_shadow import answered, clamp_shadow_map, symbol_offset
from viewil_sim.human import SHADOW_MAP_PX, HumanWorld, make_rig, plan_demo
from viewil_sim.renderer import EglUnavailableWarning, _egl_path

W, H = 160, 120


@pytest.fixture(scope="module")
def world():
    return PandaWorld()


def human_world(world, choice="auto", size=(W, H)):
    cfg = world.config
    rig = make_rig(cfg, *size)
    demo = plan_demo("pick", cfg, clutter=0, workspace=world.workspace, camera=rig.camera, seed=5)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", EglUnavailableWarning)
        return HumanWorld(cfg, rig, demo, choice)


def egl_or_skip(hw):
    if hw.grabber.kind != "egl":
        hw.close()
        pytest.skip("the EGL plugin does not load here")


def test_files_without_the_symbol_are_left_alone(tmp_path):
    not_elf = tmp_path / "plugin.so"
    not_elf.write_bytes(b"not a shared library" * 10)
    assert symbol_offset(not_elf, "glad_glGetIntegerv") is None
    assert clamp_shadow_map(not_elf, 1024) is None
    assert symbol_offset(ctypes.__file__, "glad_glGetIntegerv") is None  # a text file
    with pytest.raises(ValueError, match="at least 16 texels"):
        clamp_shadow_map(not_elf, 8)


def test_the_clamp_replaces_the_plugins_pointer_and_puts_it_back(world):
    hw = human_world(world)
    egl_or_skip(hw)
    try:
        path = _egl_path()
        assert path is not None and symbol_offset(path, "glad_glGetIntegerv") is not None
        # the world's own replacement is in place (its first frame has not been drawn): this one goes over it,
        # forwarding to the same real function
        pending = hw.grabber._clamp
        assert pending is not None and pending.slot.value == pending.replacement
        clamp = clamp_shadow_map(path, 512)
        assert clamp is not None and clamp.slot.value == clamp.replacement != clamp.real == pending.real
        clamp.restore()
        assert clamp.slot.value == clamp.real
        clamp.restore()  # twice: nothing more
        assert clamp.slot.value == clamp.real
        answers = answered()[0]
        hw.grabber.warm_up()  # the real function answered: the plugin's own shadow map, and the world says so
        assert answered()[0] == answers and hw.grabber.shadow_map_px_drawn is None
    finally:
        hw.close()


def shadow_pixels(hw):
    """Pixels that are not the hand's, with the hand there or away, whose colour changes by > 10 levels: its
    shadow (as built, before any pose is applied, the hand hangs above the table, out of view, its shadow on it).
    """
    hw.grabber.warm_up()
    rgb, _, ids = hw.grabber.grab(segmentation=True)
    hand = hw.hand.body
    hw.client.resetBasePositionAndOrientation(hand, [4.0, 4.0, -3.0], [0.0, 0.0, 0.0, 1.0])  # under the floor
    away, _, ids_away = hw.grabber.grab(segmentation=True)
    changed = np.abs(rgb.astype(int) - away.astype(int)).max(axis=-1) > 10
    return rgb, int(np.count_nonzero(changed & (ids != hand) & (ids_away != hand)))


def test_the_recordings_shadow_map_is_smaller_and_the_hand_still_casts_a_shadow(world, monkeypatch):
    small = human_world(world)
    egl_or_skip(small)
    try:
        rgb_small, shadow_small = shadow_pixels(small)
        assert small.grabber.shadow_map_px_drawn == SHADOW_MAP_PX
    finally:
        small.close()
    monkeypatch.setattr(human, "SHADOW_MAP_PX", None)
    plugin = human_world(world)  # the plugin's own 4096 x 4096 shadow map
    try:
        rgb_plugin, shadow_plugin = shadow_pixels(plugin)
        assert plugin.grabber.shadow_map_px_drawn is None
    finally:
        plugin.close()
    assert not np.array_equal(rgb_small, rgb_plugin)  # another shadow map: other pixels
    # the shadow is there with either map, about as large (softer edges with the smaller one): 53 and 55 pixels
    assert shadow_plugin > 20 and 0.5 * shadow_plugin < shadow_small < 2.0 * shadow_plugin


def test_small_warm_up_frames_leave_the_same_frames_as_full_size_ones(world, monkeypatch):
    # an odd aspect ratio: the warm-up frames are 12 x 8 here (the height raised to the 8-pixel floor)
    frames = []
    for scale in (1, renderer.WARM_UP_SCALE):
        monkeypatch.setattr(renderer, "WARM_UP_SCALE", scale)
        hw = human_world(world, size=(100, 40))
        egl_or_skip(hw)
        try:
            _, poses = hw.simulate(12, 20.0)
            hw.grabber.warm_up()
            assert hw.grabber._drawn == 2 and hw.grabber.shadow_map_px_drawn == SHADOW_MAP_PX
            drawn = []
            for i in (10, len(poses) - 1):
                hw.layout.apply(hw.client, poses[i])
                drawn.append(hw.grabber.grab(links=True))
            frames.append(drawn)
        finally:
            hw.close()
    for a, b in zip(*frames, strict=True):
        for x, y in zip(a, b, strict=True):
            assert np.array_equal(x, y)
