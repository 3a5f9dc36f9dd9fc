"""A replay of a landing a person can scrub through: inline SVG (world map, relative track over
the deck, side view over the danger zone) and a small script moving the vehicles along their
tracks from a slider, a play button and a speed choice. Self-contained: no network access, no
library. The projections are done here (pixel coordinates go to the page), so the script only
moves markers and cuts the trails at the slider's sample."""
from __future__ import annotations

import json
import math
from html import escape

import numpy as np

from tools.landing_report.figures import MODE_COLOURS, data_limits, mode_colour, nice_step, side_x, stretched_map
from tools.landing_report.trace import WARMUP_MODE, LandingTrace, Scene

W, H = 1100, 455           # SVG size (px)
PANELS = {"world": (50, 30, 430, 320), "rel": (540, 30, 250, 250), "side": (850, 30, 230, 250)}  # x, y, w, h

_SCRIPT = """
function coopReplay(root){
  var d=JSON.parse(root.querySelector('script.replay-data').textContent);
  var n=d.t.length, s=root.querySelector('input.scrub'), play=root.querySelector('button.play');
  var speed=root.querySelector('select.speed'), zoom=root.querySelector('input.zoom');
  var q=function(c){return root.querySelector('.'+c);};
  function pts(a,i){var o=[];for(var k=0;k<=i;k++){o.push(a[2*k]+','+a[2*k+1]);}return o.join(' ');}
  function put(el,a,i){el.setAttribute('cx',a[2*i]);el.setAttribute('cy',a[2*i+1]);}
  function fmt(v,dg){return (v===null||v===undefined)?'\\u2013':(v>=0?'+':'')+v.toFixed(dg);}
  function draw(i){
    var rel=zoom&&zoom.checked?d.rel_zoom:d.rel;
    q('trail-drone').setAttribute('points',pts(d.world_drone,i));
    q('trail-plat').setAttribute('points',pts(d.world_plat,i));
    q('trail-rel').setAttribute('points',pts(rel,i));
    q('trail-side').setAttribute('points',pts(d.side,i));
    q('full-rel').setAttribute('points',pts(rel,n-1));
    var zm=zoom&&zoom.checked;  // the close-up: its own deck outline and its own axes
    q('deck-full').style.display=zm?'none':''; q('axes-full').style.display=zm?'none':'';
    q('deck-zoom').style.display=zm?'':'none'; q('axes-zoom').style.display=zm?'':'none';
    put(q('m-drone'),d.world_drone,i);put(q('m-rel'),rel,i);put(q('m-side'),d.side,i);
    q('m-plat').setAttribute('transform','translate('+d.world_plat[2*i]+','+d.world_plat[2*i+1]+') rotate('+d.plat_rot[i]+')');
    var m=d.mode[i]; q('m-drone').setAttribute('fill',d.colours[m]||'#17becf');
    q('r-time').textContent='t = '+d.t[i].toFixed(1)+' s'+(d.t[i]<0?' (warm-up)':'')+'   mode: '+(m==='warmup'?'warm-up':m);
    q('r-rel').textContent='dx '+fmt(d.dx[i],2)+' m   dy '+fmt(d.dy[i],2)+' m   h '+fmt(d.h[i],2)+' m   vz rel '+fmt(d.vz[i],2)+' m/s';
    q('r-ctrl').textContent=(d.gnss[i]?'GNSS '+d.gnss[i]+'   ':'')+(d.sigma[i]!==null?'sigma '+d.sigma[i].toFixed(3)+' m   ':'')+
      (d.hor[i]!==null?'horizon '+d.hor[i]+'   ':'')+(d.ms[i]!==null?'step '+d.ms[i].toFixed(1)+' ms':'');
    var ev='';for(var k=0;k<d.ev_t.length;k++){if(d.ev_t[k]<=d.t[i]+1e-6){ev=d.ev_t[k].toFixed(1)+' s: '+d.ev_x[k];}}
    q('r-event').textContent=ev?'last event '+ev:'';
    q('r-clock').textContent=d.t[i].toFixed(1)+' s / '+d.t[n-1].toFixed(1)+' s';
  }
  var timer=null,last=null;
  function tick(now){
    if(last===null){last=now;}
    var tt=d.t[+s.value]+(now-last)/1000*parseFloat(speed.value); last=now;
    var i=+s.value; while(i<n-1&&d.t[i+1]<=tt){i++;}
    s.value=i; draw(i);
    if(i>=n-1){stop();return;}
    timer=requestAnimationFrame(tick);
  }
  function stop(){if(timer!==null){cancelAnimationFrame(timer);}timer=null;last=null;play.textContent='\\u25b6 play';}
  play.addEventListener('click',function(){
    if(timer!==null){stop();return;}
    if(+s.value>=n-1){s.value=0;}
    play.textContent='\\u275a\\u275a pause'; timer=requestAnimationFrame(tick);});
  s.addEventListener('input',function(){stop();draw(+s.value);});
  if(zoom){zoom.addEventListener('change',function(){draw(+s.value);});}
  s.max=n-1; s.value=n-1; draw(n-1);
}
document.addEventListener('DOMContentLoaded',function(){
  var all=document.querySelectorAll('.replay');for(var k=0;k<all.length;k++){coopReplay(all[k]);}
  var sel=document.querySelectorAll('select.replay-pick');
  for(var j=0;j<sel.length;j++){(function(p){
    function show(){var g=document.querySelectorAll('.replay[data-group="'+p.dataset.group+'"]');
      for(var k=0;k<g.length;k++){g[k].style.display=(g[k].dataset.key===p.value)?'':'none';}}
    p.addEventListener('change',show); show();})(sel[j]);}
});
"""


class _Map:
    """Linear map of a data box onto a panel (y up); equal: the same scale on both axes."""

    def __init__(self, panel, xlim, ylim, equal: bool):
        px, py, pw, ph = panel
        sx, sy = pw / max(xlim[1] - xlim[0], 1e-9), ph / max(ylim[1] - ylim[0], 1e-9)
        if equal:
            sx = sy = min(sx, sy)
        self.sx, self.sy = sx, sy
        cx, cy = 0.5 * (xlim[0] + xlim[1]), 0.5 * (ylim[0] + ylim[1])
        self.ox, self.oy = px + pw / 2 - sx * cx, py + ph / 2 + sy * cy
        self.xlim = ((px - self.ox) / sx, (px + pw - self.ox) / sx)
        self.ylim = ((self.oy - py - ph) / sy, (self.oy - py) / sy)
        self.panel = panel

    def __call__(self, x, y):
        return self.ox + self.sx * np.asarray(x, float), self.oy - self.sy * np.asarray(y, float)

    def flat(self, x, y) -> list:
        """[x0, y0, x1, y1, ...] rounded to 0.1 px, NaN points repeated from the last good one."""
        px, py = self(x, y)
        xy = np.column_stack([px, py])
        good = np.isfinite(xy).all(axis=1)
        if not good.any():
            xy[:] = 0.0
        else:
            idx = np.maximum.accumulate(np.where(good, np.arange(len(xy)), -1))
            idx[idx < 0] = int(np.flatnonzero(good)[0])
            xy = xy[idx]
        return np.round(xy, 1).ravel().tolist()

    def axes(self, xlabel: str, ylabel: str) -> str:
        px, py, pw, ph = self.panel
        out = [f"<rect x='{px}' y='{py}' width='{pw}' height='{ph}' fill='#fbfbfb' stroke='#999'/>"]
        for lim, horiz in ((self.xlim, True), (self.ylim, False)):
            step = nice_step(lim[1] - lim[0], 5)
            for v in np.arange(math.ceil(lim[0] / step) * step, lim[1] + 1e-9, step):
                if horiz:
                    x, _ = self(v, 0)
                    out.append(f"<line x1='{x:.1f}' y1='{py}' x2='{x:.1f}' y2='{py + ph}' stroke='#e4e4e4'/>"
                               f"<text x='{x:.1f}' y='{py + ph + 13}' font-size='10' text-anchor='middle'>{v:g}</text>")
                else:
                    _, y = self(0, v)
                    out.append(f"<line x1='{px}' y1='{y:.1f}' x2='{px + pw}' y2='{y:.1f}' stroke='#e4e4e4'/>"
                               f"<text x='{px - 4}' y='{y + 3:.1f}' font-size='10' text-anchor='end'>{v:g}</text>")
        out.append(f"<text x='{px + pw / 2}' y='{py + ph + 27}' font-size='11' text-anchor='middle'>"
                   f"{escape(xlabel)}</text><text x='{px - 34}' y='{py + ph / 2}' font-size='11' text-anchor='middle' "
                   f"transform='rotate(-90 {px - 34} {py + ph / 2})'>{escape(ylabel)}</text>")
        return "".join(out)


def _poly(m: _Map, x, y, **attrs) -> str:
    px, py = m(x, y)
    ok = np.isfinite(px) & np.isfinite(py)
    pts = " ".join(f"{a:.1f},{b:.1f}" for a, b in zip(px[ok], py[ok]))
    at = " ".join(f"{k.replace('_', '-')}='{v}'" for k, v in attrs.items())
    return f"<polyline points='{pts}' fill='none' {at}/>"


def _square(m: _Map, r: float, shape: str, **attrs) -> str:
    if shape == "square":
        return _poly(m, [-r, r, r, -r, -r], [-r, -r, r, r, -r], **attrs)
    a = np.linspace(0, 2 * np.pi, 73)
    return _poly(m, r * np.cos(a), r * np.sin(a), **attrs)


def _clip(key: str, panel) -> str:
    x, y, w, h = panel
    return f"<clipPath id='{key}'><rect x='{x}' y='{y}' width='{w}' height='{h}'/></clipPath>"


def replay_html(tr: LandingTrace, scene: Scene, key: str, group: str = "", hidden: bool = False) -> str:
    """The replay widget of one trace (key: unique on the page; group: the run selector it
    belongs to, "" none)."""
    zone = scene.zone
    D, P, R = tr.drone_enu, tr.platform_enu, tr.rel
    have_world = np.isfinite(D[:, :2]).any() and np.isfinite(P[:, :2]).any()
    if not have_world:  # a record without world positions: the relative track stands for both
        D, P = np.column_stack([R[:, :2], R[:, 2]]), np.zeros_like(R)
    xl, yl = data_limits(D[:, 0], P[:, 0]), data_limits(D[:, 1], P[:, 1], min_span=10.0)
    stretched = stretched_map(xl, yl)
    mw = _Map(PANELS["world"], xl, yl, equal=not stretched)
    mr = _Map(PANELS["rel"], data_limits(R[:, 0], [-zone.ds, zone.ds]), data_limits(R[:, 1], [-zone.ds, zone.ds]), equal=True)
    zl = 1.6 * zone.ds
    mz = _Map(PANELS["rel"], (-zl, zl), (-zl, zl), equal=True)
    sx = side_x(tr, scene)
    signed = scene.side_axis == "dx"
    sxl = data_limits(sx, [0.0])
    ms = _Map(PANELS["side"], sxl if signed else (0.0, sxl[1]), (min(-0.3, np.nanmin(R[:, 2])), data_limits(R[:, 2], [zone.hs])[1]),
              equal=False)
    # platform heading in pixels (the y axis is flipped; a stretched map bends the angle)
    c = np.nan_to_num(tr.platform_course)
    rot = np.round(-np.degrees(np.arctan2(mw.sy * np.sin(c), mw.sx * np.cos(c))), 1)

    def nz(a, dg):
        return [None if not np.isfinite(v) else round(float(v), dg) for v in a]

    data = {"t": np.round(tr.t, 2).tolist(), "world_drone": mw.flat(D[:, 0], D[:, 1]),
            "world_plat": mw.flat(P[:, 0], P[:, 1]), "rel": mr.flat(R[:, 0], R[:, 1]),
            "rel_zoom": mz.flat(R[:, 0], R[:, 1]),
            "side": ms.flat(sx, R[:, 2]), "plat_rot": rot.tolist(), "mode": [str(m) for m in tr.mode],
            "dx": nz(R[:, 0], 3), "dy": nz(R[:, 1], 3), "h": nz(R[:, 2], 3), "vz": nz(tr.rel_vz, 3),
            "sigma": nz(tr.rel_sigma, 4), "hor": [None if not np.isfinite(v) else int(v) for v in tr.horizon],
            "ms": nz(tr.solver_ms, 2), "gnss": [str(g) for g in tr.gnss],
            "ev_t": [round(e.t, 2) for e in tr.events if e.kind != "replay"],
            "ev_x": [(e.text if e.text.startswith(e.mode) else f"{e.mode}: {e.text}")[:140]
                     for e in tr.events if e.kind != "replay"],
            "colours": dict(MODE_COLOURS)}
    js = json.dumps(data, separators=(",", ":")).replace("</", "<\\/")
    plat_name, drone_name = escape(scene.platform), escape(scene.drone)
    deck = scene.deck
    g = []
    g.append("<defs>" + "".join(_clip(f"{key}-{p}", PANELS[p]) for p in PANELS) + "</defs>")
    g.append(mw.axes("east (m)", "north (m)"))
    g.append(f"<text x='{PANELS['world'][0]}' y='20' font-size='12' font-weight='bold'>world frame, top-down"
             f"{' (north stretched)' if stretched else ''}{'' if have_world else ' (no world positions: relative)'}</text>")
    g.append(f"<g clip-path='url(#{key}-world)'>"
             + _poly(mw, P[:, 0], P[:, 1], stroke="#7f7f7f", stroke_width=3, stroke_opacity=0.18)
             + _poly(mw, D[:, 0], D[:, 1], stroke="#1f77b4", stroke_width=1.2, stroke_opacity=0.2)
             + "<polyline class='trail-plat' fill='none' stroke='#7f7f7f' stroke-width='3' stroke-opacity='0.6'/>"
             + "<polyline class='trail-drone' fill='none' stroke='#1f77b4' stroke-width='1.6'/>"
             + "<path class='m-plat' d='M -9 -4 L 5 -4 L 10 0 L 5 4 L -9 4 Z' fill='#555' fill-opacity='0.8'/>"
             + "<circle class='m-drone' r='4.5' stroke='#000' stroke-width='0.8'/></g>")
    g.append(f"<g class='axes-full'>{mr.axes('dx (m)', 'dy (m)')}</g>"
             f"<g class='axes-zoom' style='display:none'>{mz.axes('dx (m)', 'dy (m)')}</g>")
    g.append(f"<text x='{PANELS['rel'][0]}' y='20' font-size='12' font-weight='bold'>{drone_name} relative to the "
             f"{deck} centre, top-down</text>")
    g.append(f"<g clip-path='url(#{key}-rel)'><g class='deck-full'>"
             + _square(mr, zone.ds, zone.shape, stroke="#000", stroke_dasharray="4 3")
             + _square(mr, zone.dl, zone.shape, stroke="#2ca02c", stroke_width=1.5) + "</g>"
             + "<g class='deck-zoom' style='display:none'>"
             + _square(mz, zone.ds, zone.shape, stroke="#000", stroke_dasharray="4 3")
             + _square(mz, zone.dl, zone.shape, stroke="#2ca02c", stroke_width=1.5) + "</g>"
             + "<polyline class='full-rel' fill='none' stroke='#1f77b4' stroke-opacity='0.2'/>"
             + "<polyline class='trail-rel' fill='none' stroke='#1f77b4' stroke-width='1.4'/>"
             + "<circle class='m-rel' r='4' fill='#1f77b4' stroke='#000' stroke-width='0.8'/></g>")
    gx = np.linspace(ms.xlim[0], ms.xlim[1], 300)
    hb = np.maximum(zone.h_min(gx, 0 * gx), 0)
    zx, zy = ms(np.r_[gx, gx[::-1]], np.r_[hb, np.zeros_like(hb)])
    g.append(ms.axes("dx (m)" if signed else "max(|dx|, |dy|) (m)", f"height above the {deck} (m)"))
    g.append(f"<text x='{PANELS['side'][0]}' y='20' font-size='12' font-weight='bold'>side view, danger zone</text>")
    g.append(f"<g clip-path='url(#{key}-side)'><polygon points='"
             + " ".join(f"{a:.1f},{b:.1f}" for a, b in zip(zx, zy)) + "' fill='#d62728' fill-opacity='0.18'/>"
             + _poly(ms, ms.xlim, [0, 0], stroke="#000")
             + _poly(ms, sx, R[:, 2], stroke="#1f77b4", stroke_opacity=0.2)
             + "<polyline class='trail-side' fill='none' stroke='#1f77b4' stroke-width='1.4'/>"
             + "<circle class='m-side' r='4' fill='#1f77b4' stroke='#000' stroke-width='0.8'/></g>")
    y0 = 395
    for k, cls in enumerate(("r-time", "r-rel", "r-ctrl", "r-event")):
        bold = " font-weight='bold'" if k == 0 else ""
        g.append(f"<text class='{cls}' x='50' y='{y0 + 14 * k}' font-size='12' style='white-space:pre'{bold}></text>")
    legend = "".join(f"<tspan fill='{mode_colour(m)}'>&#9679; {'warm-up' if m == WARMUP_MODE else m}</tspan> "
                     for m in dict.fromkeys(tr.mode))
    g.append(f"<text x='{W - 10}' y='{y0}' font-size='11' text-anchor='end'>{drone_name} colour = mode: {legend}</text>")
    g.append(f"<text x='{W - 10}' y='{y0 + 14}' font-size='11' text-anchor='end'>grey shape: {plat_name} "
             f"(heading); faint lines: the whole track</text>")
    svg = f"<svg class='replay-svg' viewBox='0 0 {W} {H}' width='100%' style='max-width:{W}px'>{''.join(g)}</svg>"
    controls = ("<div class='replay-controls'><button type='button' class='play'>&#9654; play</button> "
                "<input type='range' class='scrub' min='0' max='1' step='1' value='0' style='width:60%'> "
                "<span class='r-clock'></span> speed <select class='speed'><option value='0.5'>0.5&times;</option>"
                "<option value='1' selected>1&times;</option><option value='2'>2&times;</option>"
                "<option value='5'>5&times;</option><option value='10'>10&times;</option></select> "
                f"<label><input type='checkbox' class='zoom'> close-up over the {deck}</label></div>")
    style = " style='display:none'" if hidden else ""
    return (f"<div class='replay' id='{escape(key)}' data-key='{escape(key)}' data-group='{escape(group)}'{style}>"
            f"<script type='application/json' class='replay-data'>{js}</script>{svg}{controls}</div>")


def replay_script() -> str:
    """The script every replay widget on the page shares (include once)."""
    return f"<script>{_SCRIPT}</script>"


def replay_picker(group: str, options: list[tuple[str, str]]) -> str:
    """A selector showing one of the replays of group: options are (key, label)."""
    opts = "".join(f"<option value='{escape(k)}'>{escape(lab)}</option>" for k, lab in options)
    return f"<p>Replay of <select class='replay-pick' data-group='{escape(group)}'>{opts}</select></p>"
