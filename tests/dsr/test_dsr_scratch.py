"""The per-thread scratch arrays of ``dsr.render`` (depth and hit mask of renders that do not
return them, issue 15 part 1): never shared with a returned array, never between threads."""

from __future__ import annotations

import threading

import numpy as np

import dsr
from dsr import rendering


def _torus(n=24):
    return dsr.voxelise(lambda x, y, z: (np.sqrt(x * x + y * y) - 12.0) ** 2 + z * z - 25.0, n)


def test_returned_arrays_are_never_the_scratch():
    vol = _torus()
    cam = dsr.Camera.fit(vol.bounds, 64, 48, direction=(1.0, -1.4, 0.9))
    other = dsr.Camera.fit(vol.bounds, 64, 48, direction=(-1.0, 0.3, 1.6))
    full = dsr.render(vol, cam, outputs=("rgba", "depth", "hit_mask"))
    depth, hit = full.depth.copy(), full.hit_mask.copy()
    # renders that return neither write the scratch arrays: the earlier result must not change
    for c in (other, cam, other):
        dsr.render(vol, c, outputs=("rgba",))
    assert full.depth.tobytes() == depth.tobytes() and full.hit_mask.tobytes() == hit.tobytes()
    only_hit = dsr.render(vol, other, outputs=("hit_mask",))
    kept = only_hit.hit_mask.copy()
    dsr.render(vol, cam, outputs=("rgba",))
    assert only_hit.hit_mask.tobytes() == kept.tobytes()
    assert only_hit.hit_mask.any() and not only_hit.hit_mask.all()
    # and an rgba-only render draws what a render of every output draws
    assert dsr.render(vol, cam, outputs=("rgba",)).rgba.tobytes() == full.rgba.tobytes()


def test_the_scratch_follows_the_size_and_clear_cache_drops_it():
    vol = _torus()
    for w, h in ((40, 30), (64, 48), (40, 30)):
        cam = dsr.Camera.fit(vol.bounds, w, h)
        want = dsr.render(vol, cam, outputs=("rgba", "depth", "hit_mask")).rgba
        assert dsr.render(vol, cam, outputs=("rgba",)).rgba.tobytes() == want.tobytes()
        assert rendering._SCRATCH.arrays[0].shape == (h, w)
    rendering.clear_cache()
    assert getattr(rendering._SCRATCH, "arrays", None) is None


def test_threads_rendering_at_once_keep_their_own_scratch():
    vol = _torus()
    cams = [dsr.Camera.fit(vol.bounds, 48 + 8 * k, 40, direction=(1.0, -1.4 + 0.5 * k, 0.9)) for k in range(4)]
    want = [dsr.render(vol, c, outputs=("rgba", "depth")).rgba.tobytes() for c in cams]
    got = [[] for _ in cams]
    scratch = [None] * len(cams)
    barrier = threading.Barrier(len(cams))

    def work(k):
        barrier.wait()
        for _ in range(6):
            got[k].append(dsr.render(vol, cams[k], outputs=("rgba",), threads=1).rgba.tobytes())
        scratch[k] = rendering._SCRATCH.arrays  # this thread's

    threads = [threading.Thread(target=work, args=(k,)) for k in range(len(cams))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for k in range(len(cams)):
        assert got[k] == [want[k]] * 6
        assert scratch[k][0].shape == (cams[k].height, cams[k].width)
    assert len({id(s[0]) for s in scratch}) == len(cams)
