"""Figures: colour maps, hint overlay, the matplotlib panel, heat map, curves and the atomic figure writer."""

from __future__ import annotations

import math
import os

import cv2
import numpy as np
import pytest

from gstereo import viz
from gstereo.errors import GStereoError


def _scene(h=48, w=96):
    rng = np.random.default_rng(0)
    left = rng.integers(0, 255, (h, w, 3), dtype=np.uint8)
    gt = np.tile(np.linspace(2, 30, w, dtype=np.float32), (h, 1))
    valid = np.ones((h, w), bool)
    valid[:10] = False
    pred = gt + rng.normal(0, 2, gt.shape).astype(np.float32)
    mask = rng.random((h, w)) < 0.05
    hints = np.where(mask, gt, 0).astype(np.float32)
    return left, pred, gt, valid, hints, mask


class TestColorize:
    def test_cardinality_and_range(self):
        d = np.array([[0, 32, 64, 200], [np.nan, np.inf, -1, 10]], np.float32)
        img = viz.colorize_disparity(d, 64)
        assert img.shape == (2, 4, 3) and img.dtype == np.uint8
        assert np.array_equal(img[0, 2], img[0, 3])  # clipped at max_disp
        assert np.all(img[1, :2] == 0)  # non-finite -> black
        magma = cv2.applyColorMap(np.array([[0, 255]], np.uint8), cv2.COLORMAP_MAGMA)[0, :, ::-1]
        assert np.array_equal(img[0, 0], magma[0]) and np.array_equal(img[0, 2], magma[1])  # RGB order
        masked = viz.colorize_disparity(d, 64, valid=np.zeros(d.shape, bool))
        assert not masked.any()

    def test_exception(self):
        with pytest.raises(GStereoError, match="colormap"):
            viz.colorize_disparity(np.zeros((2, 2)), 10, cmap="rainbow")
        with pytest.raises(GStereoError, match="2D"):
            viz.colorize_disparity(np.zeros((2, 2, 3)), 10)
        with pytest.raises(GStereoError, match="max_disp"):
            viz.colorize_disparity(np.zeros((2, 2)), 0)

    def test_feature_hint_dots(self):
        img = np.full((20, 20, 3), 200, np.uint8)
        hints = np.zeros((20, 20), np.float32)
        mask = np.zeros((20, 20), bool)
        hints[10, 10], mask[10, 10] = 40.0, True
        out = viz.overlay_hints(img, hints, mask, max_disp=64, radius=2)
        colour = viz.colorize_disparity(np.full((1, 1), 40.0), 64)[0, 0]
        assert np.array_equal(out[10, 12], colour) and np.array_equal(out[8, 10], colour)  # dilated
        assert np.all(out[0, 0] == int(200 * 0.45))  # background darkened
        with pytest.raises(GStereoError, match="do not match"):
            viz.overlay_hints(img, hints[:5], mask, 64)


class TestPanel:
    def test_cardinality(self):
        left, pred, gt, valid, hints, mask = _scene()
        full = viz.panel(left, pred, gt, valid, hints, mask, {"bad3": 12.5, "avg": 1.23}, "test", max_disp=32)
        images = [ax for ax in full.axes if ax.get_images()]
        assert [ax.get_title() for ax in images] == ["left image", "disparity", "error", "hints (4.9% of the image)"]
        assert sorted(ax.get_ylabel() for ax in full.axes if not ax.get_images()) == \
            ["disparity (px)", "hint (px)", "|d - GT| (px)"]  # colour bars in px
        assert len(viz.panel(left, pred).axes) == 3  # image, disparity + its colour bar

    def test_feature_metrics_and_error_bins(self):
        left, pred, gt, valid, _, _ = _scene(64, 256)
        fig = viz.panel(left, pred, gt, valid, metrics={"bad3": 27.6, "avg": 2.82}, max_disp=32)
        assert [t.get_text() for t in fig.axes[1].texts] == [">3 = 27.6%\navg = 2.82"]
        assert viz.metric_lines({"bad3": 27.6, "avg": 2.82, "n": 5}) == [">3 = 27.6%", "avg = 2.82"]
        err = fig.axes[2].get_images()[0]
        cmap, norm = err.get_cmap(), err.norm
        bins = dict(viz.KITTI_ERROR_BINS)
        rgb = lambda e: tuple(int(round(255 * x)) for x in cmap(norm(e))[:3])  # noqa: E731
        assert rgb(0.0) == bins[0.0625] and rgb(1.0) == bins[0.5] and rgb(5.0) == bins[2.0]  # 3 px x 2^k bins
        assert rgb(60.0) == bins[math.inf]
        assert err.get_array().mask[:10].all()  # no GT: masked (black)

    def test_exception(self):
        left, pred, gt, *_ = _scene()
        with pytest.raises(GStereoError, match="does not match"):
            viz.panel(left, pred[:10])
        with pytest.raises(GStereoError, match="uint8"):
            viz.panel(left.astype(np.float32), pred)
        with pytest.raises(GStereoError, match="GT"):
            viz.panel(left, pred, gt[:10])


class TestCharts:
    def test_heatmap(self):
        grid = np.array([[5.0, 3.0, 4.0], [2.9, 2.1, np.nan]])
        fig = viz.heatmap(grid, ["k=1", "k=10"], ["0.1", "1", "10"], "bad-3", best="min", xlabel="c", ylabel="k",
                          fmt="{:.1f}", reference_best=(0, 1))
        ax = fig.axes[0]
        assert [t.get_text() for t in ax.texts] == ["5.0", "3.0", "4.0", "2.9", "2.1", "—"]
        best = [p for p in ax.patches if p.get_edgecolor()[:3] == (1.0, 0.0, 0.0)]
        assert len(best) == 1 and best[0].get_xy() == pytest.approx((1 - 0.47, 1 - 0.47))  # cell (1, 1) = 2.1
        assert [t.get_text() for t in ax.get_legend().get_texts()] == ["best", "paper's best"]
        assert ax.get_xlabel() == "c" and ax.get_ylabel() == "k"
        with pytest.raises(GStereoError, match="labels"):
            viz.heatmap(grid, ["a"], ["x", "y", "z"])
        with pytest.raises(GStereoError, match="best"):
            viz.heatmap(grid, ["a", "b"], ["x", "y", "z"], best="low")

    def test_line_plot(self):
        fig, axes = viz.new_figure()
        ax = viz.line_plot(axes[0, 0], [0.01, 0.05, 0.1], {"a": [3, 2, 1], "b": [4, np.nan, 2]}, "density", "bad-3",
                           "sweep", logx=True, points={"a": ([0.05], [2.5])}, flat=["b"])
        assert [t.get_text() for t in ax.get_legend().get_texts()] == ["a", "b", "a (paper)"]
        assert ax.get_xscale() == "log" and ax.get_xlabel() == "density" and ax.get_ylabel() == "bad-3"
        assert ax.lines[1].get_linestyle() == "--" and ax.lines[1].get_color() == ax.lines[0].get_color()  # baseline of a
        assert ax.lines[2].get_color() == ax.lines[0].get_color() and ax.lines[2].get_marker() == "D"  # paper's point
        with pytest.raises(GStereoError, match="shape"):
            viz.line_plot(ax, [1, 2, 3], {"a": [1, 2]})
        with pytest.raises(GStereoError, match="logx"):
            viz.line_plot(ax, [0, 1, 2], {"a": [1, 2, 3]}, logx=True)
        with pytest.raises(GStereoError, match="at least one"):
            viz.line_plot(ax, [1], {})


class TestSaveFigure:
    @pytest.mark.parametrize("fmt, magic", [("png", b"\x89PNG"), ("pdf", b"%PDF"), ("svg", b"<?xml")])
    def test_smoke_formats(self, tmp_path, fmt, magic):
        fig = viz.heatmap(np.eye(2), ["a", "b"], ["x", "y"])
        p = viz.save_figure(fig, tmp_path / "sub" / "kc", fmt)
        assert p.name == f"kc.{fmt}" and p.read_bytes().startswith(magic)
        assert sorted(os.listdir(tmp_path / "sub")) == [p.name]  # no temp file left
        again = viz.save_figure(viz.heatmap(np.eye(2), ["a", "b"], ["x", "y"]), tmp_path / "again", fmt)
        assert again.read_bytes() == p.read_bytes()  # no dates inside

    def test_exception(self, tmp_path):
        fig = viz.heatmap(np.eye(2), ["a", "b"], ["x", "y"])
        with pytest.raises(GStereoError, match="png, pdf, svg; got 'bmp'"):
            viz.save_figure(fig, tmp_path / "x.bmp")
        blocker = tmp_path / "file"
        blocker.write_text("not a folder")
        with pytest.raises(GStereoError, match="cannot write"):
            viz.save_figure(fig, blocker / "x.png")
