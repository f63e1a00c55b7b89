"""The HTML page of a posterior report (see :mod:`cardiotone.report`).

Plain string building with every value escaped: one file, inline CSS, no script, images as
``data:image/png;base64`` URIs, so the page reads the same offline and in any browser.
"""

from __future__ import annotations

import html
import json
from collections.abc import Mapping, Sequence
from typing import Any

__all__ = ["FIGURE_CAPTIONS", "page"]

_CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:2em auto;
max-width:1100px;padding:0 1em;color:#1b1b1b;line-height:1.45}
h1{font-size:1.45em;border-bottom:2px solid #2471a3;padding-bottom:.3em}
h2{font-size:1.2em;margin-top:2em;color:#1f4e79}
table{border-collapse:collapse;margin:.6em 0;font-size:.9em}
th,td{border:1px solid #ccd;padding:.25em .6em;text-align:right}
th{background:#eef2f7}.l{text-align:left}
caption{caption-side:bottom;text-align:left;font-size:.85em;color:#555;padding-top:.3em;
max-width:60em}
.verdict{padding:.6em 1em;border-radius:4px;margin:.6em 0}
.ok{background:#e8f6ec;border-left:5px solid #27ae60}
.bad{background:#fdecea;border-left:5px solid #c0392b}
figure{margin:1.4em 0}figure img{max-width:100%;border:1px solid #dde}
figcaption{font-size:.85em;color:#444;max-width:60em}
pre{background:#f5f5f5;padding:.6em;overflow-x:auto;font-size:.85em;white-space:pre-wrap}
.note{font-size:.85em;color:#555}
nav a{margin-right:1em}
"""

#: Caption of each figure, by file stem (also the figures' order in the page).
FIGURE_CAPTIONS = {
    "rr_histogram": "RR histogram (grey) with the posterior-predictive density band: the 3%-97% "
    "quantiles, bin by bin, of the histograms of simulated records of the observed length, one "
    "per posterior draw; the black line is their median. Bins are aligned to the measurement "
    "resolution.",
    "trace": "Trace of every parameter, one colour per independent ensemble (its walkers "
    "interleaved step by step, in time order), with the per-ensemble marginal densities. "
    "Well-mixed ensembles overlap and show no trend.",
    "rank": "Rank plots: for each ensemble, the histogram of its draws' ranks among all draws. "
    "Flat histograms (near the dotted line) mean the ensembles sample the same distribution.",
    "pair": "Pair plot of the posterior: how rates and thresholds trade off against each other.",
    "origin": "Per-beat origin probabilities over time: the posterior mean probability that "
    "each beat was triggered by the sympathetic, intrinsic or vagal channel, given its RR.",
    "pressure": "The pressure drive. Left: the per-beat arterial pressures of the fitted "
    "intervals (mmHg), the one the model senses drawn bold. Middle: the fitted sigmoids T_S(P) "
    "and T_P(P) (Ottesen 1997) against the sensed pressure; right: the rates they set, "
    "SYM T_S(P) and PARASYM T_P(P). Lines: posterior median; shaded: pointwise 90% band over "
    "posterior draws (a line where the sigmoid parameters are fixed, as by default: then only "
    "the rates carry posterior uncertainty); ticks at the bottom: the observed pressures. The "
    "curves span the observed range only.",
    "ks": "Time-rescaling goodness of fit: the rescaled intervals u_k = F(RR_k | history) are "
    "Uniform(0, 1) under the model (randomised PIT for quantized RR). Left: ECDF(u) - u at one "
    "posterior draw with the 95% Kolmogorov-Smirnov band; right: KS distances over draws.",
    "acf": "Autocorrelation of Phi^-1(u_k) at one posterior draw with the 95% band "
    "+-1.96/sqrt(N): bars outside the band are serial dependence the model does not explain.",
    "ppc": "Posterior-predictive checks: each statistic computed on simulated records (grey "
    "histogram) against the observed record (red line).",
}


def _e(x) -> str:
    return html.escape(str(x), quote=True)


def _cell(tag: str, v) -> str:
    """Numbers right-aligned to 4 significant figures; text left-aligned and escaped."""
    if v is None:
        return f"<{tag}>n/a</{tag}>"
    if isinstance(v, bool):
        return f"<{tag}>{'yes' if v else 'no'}</{tag}>"
    if isinstance(v, int):
        return f"<{tag}>{v}</{tag}>"
    if isinstance(v, float):
        return f"<{tag}>{v:.4g}</{tag}>"
    return f'<{tag} class="l">{_e(v)}</{tag}>'


def _table(table_id: str, header: Sequence[str], rows, caption: str | None = None) -> str:
    head = (
        '<th class="l">'
        + _e(header[0])
        + "</th>"
        + "".join(f"<th>{_e(h)}</th>" for h in header[1:])
    )
    body = "\n".join("<tr>" + "".join(_cell("td", v) for v in r) + "</tr>" for r in rows)
    cap = f"<caption>{_e(caption)}</caption>" if caption else ""
    return (
        f'<table id="{_e(table_id)}">{cap}<thead><tr>{head}</tr></thead>'
        f"<tbody>\n{body}\n</tbody></table>"
    )


def _ms(x):
    return None if x is None else 1e3 * x


def _record(rec: Mapping[str, Any], hrv: Mapping[str, Any]) -> str:
    s = rec["summary"]
    name = f"{rec['db']}/{rec['record']}" if rec.get("record") else "unnamed series"
    win = rec.get("window")
    rows = [
        ("record", name),
        ("window (interval indices)", json.dumps(win) if win else "whole series"),
        ("intervals N", s["n"]),
        ("duration (h)", s["duration_s"] / 3600),
        ("mean RR (ms)", _ms(s["mean_rr"])),
        ("mean HR (beats/min)", s["mean_hr"]),
        ("min RR (ms)", _ms(s["min_rr"])),
        ("max RR (ms)", _ms(s["max_rr"])),
        ("resolution (ms)", _ms(rec["resolution_s"])),
    ]
    out = [_table("record", ("quantity", "value"), rows, rec.get("note"))]
    cl = rec.get("cleaning")
    if cl:
        crow = [
            ("rule", cl["rule"]),
            ("annotations", cl["n_annotations"]),
            ("beats", cl["n_beats"]),
            ("raw intervals", cl["n_raw"]),
            ("kept intervals", cl["n_kept"]),
        ] + [(f"removed: {k}", v) for k, v in cl["removed"].items()]
        out.append(_table("cleaning", ("cleaning", "count"), crow, "cleaning of the whole record"))
    out.append(
        _table(
            "hrv",
            ("index", "value", "estimator"),
            [(k, v["value"], v["estimator"]) for k, v in hrv.items()],
            "heart-rate variability and fractal indices of the fitted window (times in ms)",
        )
    )
    return "\n".join(out)


def _model(model: Mapping[str, Any]) -> str:
    cfg = ", ".join(f"{k}={v}" for k, v in model["config"].items() if k != "name")
    priors = model["priors"]
    rows = [(p, priors.get(p, "n/a")) for p in model["param_names"]]
    sampler = model.get("sampler", {})
    desc = model.get("description")
    return (
        (f'<p id="model-description">{_e(desc[0].upper() + desc[1:])}.</p>\n' if desc else "")
        + f"<p>Model <b>{_e(model['name'])}</b> ({_e(cfg)}). Likelihood used: "
        f"<b>{_e(model['likelihood'])}</b> ({_e(model.get('likelihood_reason', ''))}).</p>\n"
        + _table(
            "priors",
            ("parameter", "prior"),
            rows,
            "independent priors (frozen scipy.stats distributions; rates in 1/s, times in s), "
            "restricted to the model's support (T_sym < T_int < T_vag [10-12])",
        )
        + f'\n<p class="note">Sampler: emcee, {_e(sampler.get("moves", ""))}; '
        f"{_e(sampler.get('chains'))} ensembles of {_e(sampler.get('nwalkers'))} walkers, "
        f"max {_e(sampler.get('max_steps'))} steps.</p>"
    )


def _convergence(conv: Mapping[str, Any]) -> str:
    cls = "ok" if conv["converged"] else "bad"
    ens = conv["ensembles"]
    rows = [
        (p, v["r_hat"], ens["rhat"][p], v["ess_bulk"], v["ess_tail"], v["tau"])
        + tuple(ens["medians"][p])
        for p, v in conv["table"].items()
    ]
    n_ens = len(ens["median_log_density"])
    acc = conv["acceptance"]
    return (
        f'<p class="verdict {cls}" id="verdict">{_e(conv["verdict"])}</p>\n'
        f"<p>{_e(conv['sampling'])}; mean acceptance "
        f"{'n/a' if acc is None else f'{acc:.3f}'}; sampling took {conv['wall_time_s']:.1f} s "
        f"({conv['ess_per_s']:.0f} bulk ESS/s, smallest over parameters).</p>\n"
        f'<p class="verdict {"ok" if ens["agree"] else "bad"}">{_e(ens["verdict"])} Median '
        "log density per ensemble: "
        + ", ".join(f"{v:.1f}" for v in ens["median_log_density"])
        + ".</p>\n"
        + _table(
            "convergence",
            (
                "parameter",
                "R-hat",
                "R-hat between ensembles",
                "ESS bulk",
                "ESS tail",
                "tau (steps)",
                *(
                    f"median, ensemble {k}" + (" (set aside)" if k in ens["set_aside"] else "")
                    for k in range(n_ens)
                ),
            ),
            rows,
            conv["note"],
        )  # fmt: skip
    )


def _posterior(post: Mapping[str, Any], origin: Mapping[str, Any] | None) -> str:
    rows_in = post["rows"]
    has_truth = any("truth" in r for r in rows_in.values())
    header = ["quantity", "unit", "median", "94% HDI low", "94% HDI high", "mean", "sd"]
    if has_truth:
        header += ["truth", "truth in HDI"]
    rows = []
    for name, r in rows_in.items():
        row = [name, r["unit"], r["median"], r["hdi94_lb"], r["hdi94_ub"], r["mean"], r["sd"]]
        if has_truth:
            row += [r.get("truth"), r.get("truth_in_hdi")]
        rows.append(row)
    out = _table("tones", header, rows, post["note"])
    if post.get("recovery"):
        cls = "bad" if "outside" in post["recovery"] else "ok"
        out = f'<p class="verdict {cls}" id="recovery">{_e(post["recovery"])}</p>\n' + out
    if post.get("at_edge"):
        out = f'<p class="verdict bad" id="prior-edge">{_e(post["at_edge"])}</p>\n' + out
    if not origin:
        out += "\n<p>Per-beat origin probabilities: not available for this model.</p>"
    else:
        share = origin["mean_share"]
        out += (
            "\n<p>Mean per-beat origin probability: "
            + ", ".join(f"{k} {v:.3f}" for k, v in share.items() if v is not None)
            + f'. <span class="note">{_e(origin["note"])}</span></p>'
        )
    return out


def _verdict(sec: Mapping[str, Any], vid: str) -> str:
    cls = "ok" if sec["ok"] else "bad"
    return f'<p class="verdict {cls}" id="{vid}">{_e(sec["verdict"])}</p>\n'


def _ppc(ppc: Mapping[str, Any]) -> str:
    rows = [
        (k, v["observed"], v["predictive_mean"], v["q03"], v["q97"], v["p_value"])
        for k, v in ppc["rows"].items()
    ]
    return _verdict(ppc, "ppc-verdict") + _table(
        "ppc",
        ("statistic", "observed", "predictive mean", "3%", "97%", "p-value"),
        rows,
        ppc.get("note"),
    )


def _goodness(good: Mapping[str, Any]) -> str:
    rows = [(k, v) for k, v in good["rows"].items()]
    return _verdict(good, "goodness-verdict") + _table(
        "goodness", ("quantity", "value"), rows, good.get("note")
    )


def _repro(rep: Mapping[str, Any]) -> str:
    versions = ", ".join(f"{k} {v}" for k, v in rep["versions"].items())
    prov = json.dumps(rep["provenance"], indent=1, default=str, sort_keys=True)
    return (
        f'<div id="reproducibility"><p>Command:</p><pre>{_e(rep.get("command") or "n/a")}</pre>'
        f"<p>Seed (sampler entropy): <code>{_e(rep.get('seed'))}</code>; data sha256 (float64 "
        f"RR values): <code>{_e(rep['data_sha256'])}</code></p><p>Versions at fit time: "
        f"{_e(versions)}</p><details><summary>Full provenance of the fit (attrs of fit.nc)"
        f"</summary><pre>{_e(prov)}</pre></details></div>"
    )


def _figures(images: Mapping[str, str]) -> str:
    out = []
    for stem, caption in FIGURE_CAPTIONS.items():
        if stem in images:
            out.append(
                f'<figure id="fig-{stem}"><img alt="{_e(stem)}" '
                f'src="data:image/png;base64,{images[stem]}">'
                f"<figcaption>{_e(caption)}</figcaption></figure>"
            )
    return "\n".join(out)


def _pressure(pr: Mapping[str, Any]) -> str:
    series = [
        (k, v["n"], v["min"], v["median"], v["max"], v["sensed"]) for k, v in pr["series"].items()
    ]
    curves = [
        (r["curve"], f"{r['pressure_quantile']:.0%}", r["pressure_mmHg"], r["median"],
         r["lower"], r["upper"])
        for r in pr["rows"]
    ]  # fmt: skip
    fixed = ", ".join(f"{k} = {v}" for k, v in pr["sigmoid_parameters"].items())
    delays = ", ".join(f"{k} = {v}" for k, v in pr["delays_beats"].items())
    return (
        f"<p>Sigmoid parameters: {_e(fixed)} (mmHg for pref_*); delays {_e(delays)} beats.</p>\n"
        + _table(
            "pressure-series",
            ("pressure", "intervals", "min (mmHg)", "median (mmHg)", "max (mmHg)", "sensed"),
            series,
            "per-beat pressures of the fitted intervals",
        )
        + "\n"
        + _table(
            "pressure-sigmoids",
            ("curve", "quantile of P", "P (mmHg)", "median", "90% low", "90% high"),
            curves,
            pr["note"],
        )
    )


def _identification(ident: Mapping[str, Any] | None) -> str:
    if not ident:
        return "<p>Not computed for this report.</p>"
    rows = [
        [k, r["scale"], r["contraction"], r["prior_edge"] or "-", r["label"]]
        for k, r in ident["rows"].items()
    ]
    return _verdict(ident, "identification-verdict") + _table(
        "identification",
        ("quantity", "scale", "contraction", "prior edge", "label"),
        rows,
        ident["note"],
    )


def page(content: Mapping[str, Any], images: Mapping[str, str]) -> str:
    """The whole HTML document; ``images`` maps figure stems to base64 PNG text."""
    sections = [
        ("record", "Record and cleaning", _record(content["record"], content["hrv"])),
        ("model", "Model and priors", _model(content["model"])),
        ("convergence-section", "Convergence", _convergence(content["convergence"])),
        (
            "posterior",
            "Posterior: tones, thresholds, origin fractions, mean HR",
            _posterior(content["posterior"], content.get("origin")),
        ),
        *(
            [("pressure", "Pressure drive and fitted sigmoids", _pressure(content["pressure"]))]
            if "pressure" in content
            else []
        ),
        (
            "checks",
            "Model checks",
            "<h3>Goodness of fit by time rescaling</h3>\n"
            + _goodness(content["goodness"])
            + "\n<h3>Posterior-predictive checks</h3>\n"
            + _ppc(content["ppc"]),
        ),
        (
            "identification",
            "What the data identify",
            _identification(content.get("identification")),
        ),
        ("figures", "Figures", _figures(images)),
        ("repro", "Reproducibility", _repro(content["reproducibility"])),
    ]
    return document(
        content["title"],
        content["created"],
        "Rates (tones) in spikes/s, times in ms unless stated.",
        sections,
    )


def document(title: str, created: str, units: str, sections) -> str:
    """An HTML page: title, creation note with ``units``, a navigation bar and one
    ``<section>`` per (id, heading, body HTML) of ``sections``."""
    nav = " ".join(f'<a href="#{sid}">{_e(head)}</a>' for sid, head, _ in sections)
    body = "\n".join(
        f'<section id="{sid}"><h2>{_e(t)}</h2>\n{b}</section>' for sid, t, b in sections
    )
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        '<link rel="icon" href="data:,">'
        f"<title>{_e(title)}</title><style>{_CSS}</style></head><body>\n"
        f'<h1>{_e(title)}</h1>\n<p class="note">Created {_e(created)} by cardiotone. {units}'
        f"</p>\n<nav>{nav}</nav>\n{body}\n</body></html>\n"
    )
