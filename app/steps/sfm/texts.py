"""Texts of the Structure-from-motion step: the match counts line and the degeneracy report."""
from __future__ import annotations

from html import escape


def counts_line(m, missing: str, stale: bool) -> str:
    """One line about the shown pair's matches (PairMatches ``m``); ``missing``: what the
    step still needs ('' when ready); stale: the matches changed since the reconstruction."""
    if missing:
        return missing
    c = m.counts()
    if not len(m):
        return "No matches for this pair: press Match, or Add them by hand."
    text = (f"{len(m)} matches: {c['auto']} kept by the epipolar filter, {c['manual']} by hand, "
            f"{c['outlier']} rejected (red, not used)")
    return text + (" · changed since the reconstruction: press Reconstruct" if stale else "")


def report_html(report: dict, views, rms_px: float | None = None) -> str:
    """The degeneracy report of a reconstruction's ``report()`` (rich text); rms_px: the
    re-projection RMS (px) of the final points over the used observations."""
    if not report:
        return "No reconstruction yet: match the images, then press Reconstruct."
    mo = report["motion"]
    rows = [f"<b>{report['n_points']} points</b> from {report['n_observations']} observations; "
            f"{sum(report['registered'])} of {report['n_views']} views posed",
            f"first pair's motion: <b>{escape(mo['method'])}</b>, nullity of the generalised "
            f"system <b>{mo['nullity']}</b>, {mo['inliers']} RANSAC inliers",
            "scale: " + ("metric (a non-central camera)" if report["scale_known"]
                         else "unknown (two central cameras: the baseline is 1)")]
    for name, b in report.get("bundles", {}).items():
        rows.append(f"{escape(name)} BA: {b['iterations']} iterations, RMS {b['rms_start']:.4g} → "
                    f"{b['rms']:.4g} px (to first order)")
    if rms_px is not None:
        rows.append(f"re-projection error of the final points: RMS {rms_px:.3f} px")
    for k, v in enumerate(views):
        if not report["registered"][k]:
            rows.append(f"view {k} ({escape(v.name)}) could not be posed")
    warns = list(mo["warnings"]) + list(report.get("warnings", []))
    rows += [f"⚠ {escape(w)}" for w in warns]
    return "<br>".join(rows)
