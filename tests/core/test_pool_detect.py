"""Detection in worker processes, a chessboard's strategies as separate tasks (some run
ahead of need): whatever order the tasks finish in, every image gets what one process
running the strategies in order gives."""
import concurrent.futures as cf
import random
import time
from itertools import permutations
from pathlib import Path

import numpy as np
import pytest

from core.jobs import Reporter
from core.targets import detect as det
from core.targets import detect_images, parse_target
from core.targets.detect import StageResult, _failed, settle, wait_for_workers

DATA = Path(__file__).resolve().parents[3] / "shared" / "data"
if not DATA.is_dir():
    DATA = Path("/work/shared/data")
# Images whose board only a later strategy finds (benchmarks/detection.py). Not used:
# Fisheye190deg5.jpg, found by 2× upscaling after SB fails — OpenCV 5.1's
# findChessboardCornersSB finds its board or not depending on the calls made before in
# the same process: its answer there is not a function of the image.
STAGES = ("classic", "sb", "upscaled", "rectified")


def _found(name, seconds):
    im = _failed(name, None, "ok", name, {"time_s": seconds})
    return StageResult(im, seconds)


def test_the_answer_is_the_first_strategy_that_finds_it_in_any_order_of_arrival():
    miss = StageResult(None, 0.5, np.zeros((2, 2), np.uint8))
    stages = [miss, miss, _found("upscaled", 0.25), _found("rectified", 2.0)]
    for order in permutations(range(4)):
        got = [None] * 4
        answers = []
        for j in order:
            got[j] = stages[j]
            answers.append(settle(got))
        first = next(a for a in answers if a[0])
        assert first[1].reason == "upscaled" and first[2] == pytest.approx(1.25)
        # settled exactly when stages 0-2 are all back, whatever came before
        assert sum(not a[0] for a in answers) == max(order.index(j) for j in range(3))
    assert settle([miss, miss]) == (True, None, 1.0)
    assert settle([miss, None, _found("x", 1.0)]) == (False, None, 0.5)


def _same(a, b):
    assert (a.image_id, a.detection, a.reason) == (b.image_id, b.detection, b.reason)
    np.testing.assert_array_equal(a.pixels, b.pixels)
    np.testing.assert_array_equal(a.point_ids, b.point_ids)
    np.testing.assert_array_equal(a.sigma_px, b.sigma_px)
    np.testing.assert_array_equal(a.point_flags, b.point_flags)
    qa, qb = ({k: v for k, v in q.items() if k != "time_s"} for q in (a.quality, b.quality))
    assert qa == pytest.approx(qb, nan_ok=True) and qa.get("method") == qb.get("method")


@pytest.mark.slow
@pytest.mark.skipif(not DATA.is_dir(), reason="shared real data not present")
@pytest.mark.parametrize("folder, names, board, methods", [
    ("ocamcalib_kaidan_catadioptric", ["KaidanOmni12.jpg", "KaidanOmni8.jpg", "KaidanOmni1.jpg"],
     "11x7", ["sb", "rectified-sb", "classic"]),
    # 1280 px: the classic finder fails at half resolution, then finds at full / SB finds
    ("ocamcalib_mei_catadioptric", ["imgMei_005.jpg"], "8x6", ["classic"]),
    ("ccalib_omnidir_catadioptric", ["9.jpg"], "9x6", ["sb"])])
def test_two_workers_give_one_process_results_on_images_only_fallbacks_find(
        monkeypatch, folder, names, board, methods):
    monkeypatch.setattr(det, "_free_core", lambda busy: True)   # run ahead even if loaded
    board = parse_target(f"chessboard:{board}:1")
    srcs = [DATA / folder / "images" / n for n in names]
    srcs.append(np.full((480, 640), 128, np.uint8))          # + one without a board
    one = detect_images(srcs, board, workers=1)
    assert [im.quality.get("method") for im in one.images.values()] == methods + [None]
    for _ in range(2):        # the second run starts with the first's tasks run ahead
        two = detect_images(srcs, board, workers=2)
        assert two.ids() == one.ids() and two.image_size == one.image_size
        for a, b in zip(one.images.values(), two.images.values()):
            _same(a, b)
    wait_for_workers(timeout=60)


# a scripted search: image -> the first strategy that finds its board (None: none does),
# each strategy taking a random time; the pool's threads stand in for processes
SCRIPT = ["classic", "sb", None, "rectified", "upscaled", "classic", "sb", "rectified"]


def _scripted(args):
    source, target, opts, iid, stage, gray = args
    time.sleep(random.uniform(0.0, 0.02) * (1 + STAGES.index(stage)))
    first = SCRIPT[source]
    seconds = 0.1 * (1 + STAGES.index(stage))
    decoded = None if gray is not None else np.zeros((48, 64), np.uint8)
    if first is None or STAGES.index(stage) < STAGES.index(first):
        return StageResult(None, seconds, decoded)
    im = _failed(iid, str(source), "ok", f"{stage} after {STAGES.index(first)}",
                 {"time_s": seconds, "method": stage})
    return StageResult(im, seconds)


@pytest.mark.parametrize("seed, ahead", [(0, True), (1, True), (2, True), (3, True), (4, False)])
def test_any_order_of_finishing_tasks_gives_the_in_order_answers(monkeypatch, seed, ahead):
    random.seed(seed)
    monkeypatch.setattr(det, "_free_core", lambda busy: ahead)
    monkeypatch.setattr(det, "_task", _scripted)
    ex = cf.ThreadPoolExecutor(2)
    monkeypatch.setattr(det, "_pool", lambda n: ex)
    results, calls = {}, []
    srcs = list(range(len(SCRIPT)))
    det._run_pool(srcs, parse_target("chessboard:9x6:1"), det.DetectOptions(),
                  [f"i{k}" for k in srcs], 2, results,
                  Reporter(lambda *a: calls.append(a), None, total=len(srcs)), None)
    assert sorted(results) == srcs and [c[0] for c in calls] == list(range(1, 9))
    for k, first in enumerate(SCRIPT):
        im = results[k]
        if first is None:
            assert im.detection == "no target" and im.quality["time_s"] == pytest.approx(1.0)
            assert im.quality["width"] == 64
        else:
            j = STAGES.index(first)
            assert im.quality["method"] == first
            assert im.quality["time_s"] == pytest.approx(0.1 * (j + 1) * (j + 2) / 2)
    ex.shutdown(wait=True)
    assert not det._BUSY


def test_work_is_run_ahead_only_on_a_core_no_other_process_wants(monkeypatch):
    cores = det.default_workers()
    monkeypatch.setattr(det.os, "getloadavg", lambda: (cores - 1.0, 0.0, 0.0))
    assert det._free_core(1)                  # the load is mostly this pool's own workers
    monkeypatch.setattr(det.os, "getloadavg", lambda: (cores + 3.0, 0.0, 0.0))
    assert not det._free_core(1)              # other processes want every core
