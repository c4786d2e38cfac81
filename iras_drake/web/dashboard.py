"""The instructor dashboard (``iras dashboard``): Starlette + Jinja2, plots drawn by plotly.js.

Pages: ``/`` the trainees with their proficiency per exercise; ``/trainee/{name}`` one trainee's
sessions (links to their reports and replays) and learning curves per metric with the expert
band (mean +- ``band_sd`` sd of the expert cohort, the proficiency criterion of the rules);
``/cohort`` the groups compared per test (thesis 6.1.2, Fig 6-4, from the live record);
``/session/{id}/files/{path}`` the files of a session folder; ``/static/plotly.min.js`` the
script of the installed plotly package (nothing is fetched from the network). JSON beside the
pages: ``/api/trainees``, ``/api/trainee/{name}/curves``. Anything unknown is a 404 page.

Security (docs/architecture.md, "Servers"): bound to loopback unless asked; erasing a trainee
(``POST /trainee/{name}/erase``) needs the per-run secret -- presented once as ``?key=`` in the
URL printed in the terminal, then kept in an HttpOnly, SameSite=Strict cookie -- and a request
from the dashboard's own origin.
"""

from __future__ import annotations

import math
import socket
import threading
import time
from pathlib import Path
from urllib.parse import quote

import numpy as np
from starlette.applications import Starlette
from starlette.exceptions import HTTPException
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse, RedirectResponse, Response
from starlette.routing import Route
from starlette.templating import Jinja2Templates

from iras_drake.evaluation.metrics import METRIC_UNITS
from iras_drake.records.rules import LEVELS, ProficiencyRules, Reference, threshold
from iras_drake.records.store import Store, curve_rows
from iras_drake.web.security import RunSecret, origin_allowed

TEMPLATES = Path(__file__).resolve().parents[1] / "resources" / "templates" / "dashboard"
COOKIE = "iras_key"
#: Trainees per page of the list.
PER_PAGE = 100
#: Colours of the plots (the browser test looks for them on the pixels).
CURVE_RGB = (214, 39, 40)
BAND_RGB = (44, 160, 44)
GROUP_RGB = [(31, 119, 180), (255, 127, 14), (148, 103, 189), (140, 86, 75)]
PHASE_SYMBOL = {"familiarisation": "diamond", "practice": "circle", "test": "square", "guided": "x"}


def plotly_js() -> Path:
    """plotly.min.js of the installed plotly package."""
    import plotly

    return Path(plotly.__file__).parent / "package_data" / "plotly.min.js"


def _rgb(c, a: float = 1.0) -> str:
    return f"rgba({c[0]},{c[1]},{c[2]},{a})"


def curve_figures(
    rows: list[dict], metric: str, exercises: list[str], refs: dict[str, Reference], rules: ProficiencyRules
) -> list[dict]:
    """One plotly figure (data + layout, plain JSON) per exercise: the metric over the trainee's
    trials (guided replays left out: the robot moved the hands) and the expert band."""
    unit = METRIC_UNITS.get(metric, "")
    figs = []
    for ex in exercises:
        pts = [
            (r["seq"], r["values"][ex], r["phase"])
            for r in rows
            if ex in r["values"] and r["phase"] != "guided"
        ]
        if not pts:
            continue
        x = [p[0] for p in pts]
        data = []
        ref = refs.get(ex)
        if ref is not None:
            lo, hi = ref.mean - rules.band_sd * ref.sd, ref.mean + rules.band_sd * ref.sd
            x0, x1 = min(x) - 0.5, max(x) + 0.5
            data.append(
                {
                    "type": "scatter",
                    "x": [x0, x1, x1, x0, x0],
                    "y": [lo, lo, hi, hi, lo],
                    "fill": "toself",
                    "fillcolor": _rgb(BAND_RGB, 0.35),
                    "line": {"width": 0},
                    "mode": "lines",
                    "name": f"expert mean ± {rules.band_sd:g} sd",
                    "hoverinfo": "skip",
                }
            )
            data.append(
                {
                    "type": "scatter",
                    "x": [x0, x1],
                    "y": [threshold(ref, rules)] * 2,
                    "mode": "lines",
                    "line": {"color": _rgb(BAND_RGB), "dash": "dash", "width": 1},
                    "name": "proficiency criterion",
                }
            )
        data.append(
            {
                "type": "scatter",
                "x": x,
                "y": [p[1] for p in pts],
                "mode": "lines+markers",
                "name": "trainee",
                "line": {"color": _rgb(CURVE_RGB), "width": 3},
                "marker": {
                    "size": 9,
                    "color": _rgb(CURVE_RGB),
                    "symbol": [PHASE_SYMBOL.get(p[2], "circle") for p in pts],
                },
                "text": [p[2] for p in pts],
            }
        )
        figs.append(
            {
                "id": f"curve-{ex or 'trial'}",
                "exercise": ex or "whole trial",
                "data": data,
                "layout": {
                    "title": {"text": f"{ex or 'whole trial'}: {metric}" + (f" ({unit})" if unit else "")},
                    "xaxis": {"title": {"text": "trial (in recording order)"}},
                    "yaxis": {"title": {"text": metric}},
                    "height": 320,
                    "margin": {"l": 60, "r": 20, "t": 40, "b": 45},
                    "showlegend": True,
                    "paper_bgcolor": "white",
                    "plot_bgcolor": "white",
                },
            }
        )
    return figs


def cohort_figure(
    rows: list[tuple], metric: str, exercise: str, cohort: str | None
) -> tuple[dict, list[dict]]:
    """The groups compared per test (k-th test of each trainee): mean +- sd over trainees, and a
    table per group (trainees, tests, mean of each trainee's last test)."""
    per: dict[str, dict[str, list[float]]] = {}
    groups: dict[str, str] = {}
    for name, grp, coh, _sid, _num, ex, val in rows:
        if ex != exercise or (cohort and coh != cohort):
            continue
        per.setdefault(name, {}).setdefault("v", []).append(val)
        groups[name] = grp or "(no group)"
    data, table = [], []
    for i, g in enumerate(sorted(set(groups.values()))):
        names = [n for n in per if groups[n] == g]
        k = max(len(per[n]["v"]) for n in names)
        xs, ms, sds = [], [], []
        for j in range(k):
            v = [per[n]["v"][j] for n in names if len(per[n]["v"]) > j]
            xs.append(j + 1)
            ms.append(float(np.mean(v)))
            sds.append(float(np.std(v, ddof=1)) if len(v) > 1 else 0.0)
        c = GROUP_RGB[i % len(GROUP_RGB)]
        data.append(
            {
                "type": "scatter",
                "x": xs,
                "y": ms,
                "mode": "lines+markers",
                "name": f"group {g}",
                "line": {"color": _rgb(c), "width": 3},
                "error_y": {"type": "data", "array": sds, "visible": True, "color": _rgb(c, 0.6)},
            }
        )
        last = [per[n]["v"][-1] for n in names]
        table.append(
            {
                "group": g,
                "trainees": len(names),
                "tests": sum(len(per[n]["v"]) for n in names),
                "last_mean": float(np.mean(last)),
                "last_sd": float(np.std(last, ddof=1)) if len(last) > 1 else math.nan,
                "last": last,
            }
        )
    if len(table) >= 2 and all(len(g["last"]) >= 2 for g in table[:2]):
        from iras_drake.evaluation.stats import t_test

        # Welch's t-test of the first two groups' last tests, one value per trainee (6.1.2)
        table[0]["welch_p"] = t_test(table[0]["last"], table[1]["last"]).p
    unit = METRIC_UNITS.get(metric, "")
    fig = {
        "id": "cohort",
        "data": data,
        "layout": {
            "title": {
                "text": f"{exercise or 'whole trial'}: {metric}"
                + (f" ({unit})" if unit else "")
                + " per test, mean ± sd over the group's trainees"
            },
            "xaxis": {"title": {"text": "test (k-th of each trainee)"}},
            "yaxis": {"title": {"text": metric}},
            "height": 380,
            "paper_bgcolor": "white",
            "plot_bgcolor": "white",
        },
    }
    return fig, table


async def _form(request: Request, limit: int = 8192) -> dict[str, str]:
    """A small urlencoded form body (the erase form) as a dict; larger bodies are refused."""
    from urllib.parse import parse_qsl

    body = await request.body()
    if len(body) > limit:
        raise HTTPException(413, "request too large")
    return dict(parse_qsl(body.decode("utf-8", "replace")))


def create_app(
    store: Store,
    rules: ProficiencyRules | None = None,
    secret: RunSecret | None = None,
    origins: list[str] | None = None,
) -> Starlette:
    """The dashboard on ``store``; ``origins``: the origins it serves (for the erase check)."""
    rules = rules or ProficiencyRules()
    secret = secret or RunSecret()
    allowed = list(origins or [])
    templates = Jinja2Templates(directory=str(TEMPLATES))
    templates.env.filters["level"] = lambda s: (s or "-").replace("_", " ")
    templates.env.filters["num"] = lambda v: (
        "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else (f"{v:.4g}")
    )

    def page(request: Request, name: str, status: int = 200, **ctx) -> Response:
        resp = templates.TemplateResponse(
            request, name, {"exercises": list(rules.exercises), **ctx}, status_code=status
        )
        key = request.query_params.get("key")
        if key is not None and secret.verify(key):
            resp.set_cookie(COOKIE, key, httponly=True, samesite="strict")
        return resp

    def authorised(request: Request) -> bool:
        return secret.verify(request.cookies.get(COOKIE))

    def trainee_or_404(name: str) -> dict:
        t = store.find_trainee(name)
        if t is None:
            raise HTTPException(404, f"no trainee {name!r} in the record")
        return t

    def current(prof: dict[str, dict]) -> tuple[str, str]:
        for e in rules.exercises:
            p = prof.get(e)
            if p is None:
                return e, "not started"
            if p["status"] != "proficient":
                return e, p["level"]
        return "-", "curriculum complete"

    async def index(request: Request) -> Response:
        with store.snapshot():
            return _index(request)

    def _index(request: Request) -> Response:
        q = request.query_params.get("q", "")[:60]
        try:
            per = min(max(int(request.query_params.get("per_page", PER_PAGE)), 1), 1000)
            page_no = max(int(request.query_params.get("page", 1)), 1)
        except ValueError:
            raise HTTPException(404, "page and per_page are whole numbers") from None
        total = store.count_trainees(q)
        pages = max(1, -(-total // per))
        if page_no > pages:
            raise HTTPException(404, f"no page {page_no} (of {pages})")
        rows = store.trainees((page_no - 1) * per, per, q)
        for r in rows:
            r["current"], r["level"] = current(r["proficiency"])
            r["n_proficient"] = sum(p["status"] == "proficient" for p in r["proficiency"].values())
            r["cells"] = [
                (r["proficiency"].get(e) or {}).get("status", "not_started") for e in rules.exercises
            ]
        return page(
            request,
            "index.html",
            trainees=rows,
            authorised=authorised(request),
            total=total,
            page_no=page_no,
            pages=pages,
            per_page=per,
            q=q,
        )

    def _metric(request: Request) -> str:
        metric = request.query_params.get("metric", rules.metric)
        if len(metric) > 80:
            raise HTTPException(404, "no such metric")
        return metric

    def _refs(sessions: list[dict], metric: str) -> dict[str, Reference]:
        """The expert references of the trainee's latest session's expert model."""
        cfg = sessions[-1]["config"] if sessions else {}
        if cfg.get("expert_model"):
            return store.references(metric, cfg["expert_model"], cfg.get("expert_model_version"))
        return store.references(metric)

    async def trainee(request: Request) -> Response:
        with store.snapshot():
            return _trainee(request)

    def _trainee(request: Request) -> Response:
        t = trainee_or_404(request.path_params["name"])
        metric = _metric(request)
        sessions = store.sessions(t["id"])
        values = store.values(t["id"])
        rows = curve_rows(store.trials(t["id"]), values, metric)
        figs = curve_figures(rows, metric, list(rules.exercises) + [""], _refs(sessions, metric), rules)
        for s in sessions:
            out = Path(s["out_dir"])
            s["report"] = (out / "report" / "index.html").is_file()
            s["replay"] = (out / "replay.html").is_file()
        names = list(METRIC_UNITS) + sorted({n for _, _, n, _, u in values if u == ""})
        return page(
            request,
            "trainee.html",
            trainee=t,
            sessions=sessions,
            figures=figs,
            metric=metric,
            metrics=names,
            proficiency=store.proficiency(t["id"]),
            authorised=authorised(request),
            n_trials=len(rows),
            levels=LEVELS,
        )

    async def curves_api(request: Request) -> Response:
        with store.snapshot():
            return _curves_api(request)

    def _curves_api(request: Request) -> Response:
        t = trainee_or_404(request.path_params["name"])
        metric = _metric(request)
        rows = store.curves(t["id"], metric)
        refs = _refs(store.sessions(t["id"]), metric)
        return JSONResponse(
            {
                "trainee": t["pseudonym"],
                "metric": metric,
                "trials": [
                    {"seq": r["seq"], "phase": r["phase"], "session": r["session_id"], "values": r["values"]}
                    for r in rows
                ],
                "expert": {e: {"mean": r.mean, "sd": r.sd, "n": r.n} for e, r in refs.items()},
            }
        )

    async def trainees_api(request: Request) -> Response:
        with store.snapshot():
            return _trainees_api(request)

    def _trainees_api(request: Request) -> Response:
        return JSONResponse(store.trainees())

    async def cohort(request: Request) -> Response:
        with store.snapshot():
            return _cohort(request)

    def _cohort(request: Request) -> Response:
        metric = _metric(request)
        exercise = request.query_params.get("exercise", rules.exercises[0])
        if exercise not in (*rules.exercises, ""):
            raise HTTPException(404, f"no exercise {exercise!r}")
        coh = request.query_params.get("cohort") or None
        fig, table = cohort_figure(store.group_values(metric), metric, exercise, coh)
        return page(
            request,
            "cohort.html",
            figure=fig,
            table=table,
            metric=metric,
            exercise=exercise,
            cohort=coh,
            metrics=list(METRIC_UNITS),
        )

    async def session_file(request: Request) -> Response:
        try:
            sid = int(request.path_params["sid"])
        except ValueError:
            raise HTTPException(404, "no such session") from None
        s = store.session(sid)
        if s is None:
            raise HTTPException(404, f"no session {sid} in the record")
        root = Path(s["out_dir"]).resolve()
        path = (root / request.path_params["path"]).resolve()
        if root not in path.parents or not path.is_file():
            raise HTTPException(404, "no such file in this session")
        return FileResponse(path)

    async def erase(request: Request) -> Response:
        name = request.path_params["name"]
        form = await _form(request)
        origin = request.headers.get("origin")
        if not (
            secret.verify(form.get("key") or request.cookies.get(COOKIE)) and origin_allowed(origin, allowed)
        ):
            return page(
                request,
                "error.html",
                status=403,
                code=403,
                message="erasing records needs the key of this dashboard run (open the URL printed in "
                "the terminal) and a request from the dashboard's own page",
            )
        trainee_or_404(name)
        if form.get("confirm") != name:
            return page(
                request,
                "error.html",
                status=400,
                code=400,
                message=f"type the pseudonym {name!r} to confirm the erasure",
            )
        store.erase_trainee(name)
        return RedirectResponse("/?erased=" + quote(name), status_code=303)

    async def plotly(request: Request) -> Response:
        return FileResponse(
            plotly_js(), media_type="application/javascript", headers={"Cache-Control": "max-age=86400"}
        )

    async def not_found(request: Request, exc: HTTPException) -> Response:
        code = getattr(exc, "status_code", 404)
        return page(
            request,
            "error.html",
            status=code,
            code=code,
            message=getattr(exc, "detail", "not found") if code == 404 else "request not allowed",
        )

    async def server_error(request: Request, exc: Exception) -> Response:
        return page(request, "error.html", status=500, code=500, message=f"{type(exc).__name__}: {exc}")

    routes = [
        Route("/", index),
        Route("/trainee/{name}", trainee),
        Route("/trainee/{name}/erase", erase, methods=["POST"]),
        Route("/cohort", cohort),
        Route("/session/{sid}/files/{path:path}", session_file),
        Route("/api/trainees", trainees_api),
        Route("/api/trainee/{name}/curves", curves_api),
        Route("/static/plotly.min.js", plotly),
    ]
    return Starlette(
        routes=routes,
        exception_handlers={HTTPException: not_found, 404: not_found, 405: not_found, 500: server_error},
    )


class DashboardServer:
    """The dashboard served by uvicorn in a background thread (for the command, tests, benchmark)."""

    def __init__(
        self,
        store: Store,
        host: str = "127.0.0.1",
        port: int = 0,
        rules: ProficiencyRules | None = None,
        secret: RunSecret | None = None,
    ) -> None:
        import uvicorn

        self.secret = secret or RunSecret()
        self.sock = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_STREAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind((host, port))
        self.port = self.sock.getsockname()[1]
        shown = f"[{host}]" if ":" in host else host
        self.url = f"http://{shown}:{self.port}"
        origins = [self.url] + ([f"http://localhost:{self.port}"] if host == "127.0.0.1" else [])
        self.app = create_app(store, rules, self.secret, origins)
        self.server = uvicorn.Server(
            uvicorn.Config(self.app, log_level="warning", access_log=False, lifespan="off")
        )
        self.thread = threading.Thread(target=self.server.run, kwargs={"sockets": [self.sock]}, daemon=True)

    def start(self) -> DashboardServer:
        """Start serving; returns when the server accepts requests."""
        self.thread.start()
        t0 = time.monotonic()
        while not self.server.started:
            if not self.thread.is_alive() or time.monotonic() - t0 > 30:
                raise RuntimeError("the dashboard server did not start")
            time.sleep(0.02)
        return self

    def stop(self) -> None:
        """Stop serving."""
        self.server.should_exit = True
        self.thread.join(timeout=10)
        self.sock.close()

    def __enter__(self) -> DashboardServer:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
