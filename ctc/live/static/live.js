// The live view's page: one websocket carrying the feed's topics; tables as text, plots with uPlot.
"use strict";
(function () {
  const token = new URLSearchParams(location.search).get("token") || "";
  const $ = (id) => document.getElementById(id);
  const COLOURS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e"];
  const state = { stamps: {}, serverNow: 0, clientAt: 0, forcingHz: null, plots: {} };

  function fmt(value, digits) {
    return value === null || value === undefined ? "–" : Number(value).toFixed(digits);
  }
  function text(id, value, cls) {
    const el = $(id);
    el.textContent = value;
    if (cls !== undefined) el.className = cls;
  }
  function rows(tbody, items) {  // items: arrays of [text, className]
    const body = $(tbody);
    body.replaceChildren(...items.map((cells) => {
      const tr = document.createElement("tr");
      for (const [value, cls, id] of cells) {
        const td = document.createElement("td");
        td.textContent = value;
        if (cls) td.className = cls;
        if (id) td.id = id;
        tr.appendChild(td);
      }
      return tr;
    }));
  }
  function age(topic) {
    const stamp = state.stamps[topic];
    if (!stamp) return "";
    const s = state.serverNow + (Date.now() - state.clientAt) / 1000 - stamp;
    return s < 2 ? "" : `(${s.toFixed(0)} s ago)`;
  }

  function plot(name, el, opts, data) {
    let u = state.plots[name];
    if (!u) {
      u = state.plots[name] = new uPlot(Object.assign({ width: 520, height: 220, legend: { live: false } }, opts), data, $(el));
    } else {
      if (u.series.length !== data.length) { u.destroy(); delete state.plots[name]; return plot(name, el, opts, data); }
      u.setData(data);
    }
    return u;
  }

  const show = {
    mfc(v) {
      rows("flows", Object.entries(v.units).map(([name, u]) => {
        const off = u.flow_slpm !== null && u.setpoint_slpm !== null && Math.abs(u.flow_slpm - u.setpoint_slpm) > Math.max(0.05 * u.setpoint_slpm, 0.5);
        return [[name], [fmt(u.flow_slpm, 2), "num" + (off ? " bad" : ""), `flow-${name}`], [fmt(u.setpoint_slpm, 2), "num", `setpoint-${name}`],
                [u.flow_slpm === null ? "no reply" : "", "bad"]];
      }));
      text("phi", fmt(v.phi, 3));
      text("velocity", fmt(v.bulk_velocity_m_s, 2));
    },
    interlocks(v) {
      text("armed", v.armed ? "armed" : "disarmed (fuel cannot flow)", v.armed ? "ok" : "idle");
      rows("rules", Object.entries(v.rules).map(([rule, s]) => [[rule], [s, s.startsWith("TRIPPED") ? "bad" : (v.armed ? "ok" : "idle"), `rule-${rule}`]]));
      if (v.trip) show.trip(v.trip);
    },
    trip(v) { text("trip-reason", `${v.kind}: ${v.reason}`, "bad"); },
    solenoid(v) {
      text("solenoid-state", v.open ? "OPEN (heartbeat running)" : "closed", v.open ? "bad" : "ok");
      text("heartbeat", `period ${fmt(v.heartbeat_period_s, 2)} s, worst gap ${fmt(1000 * v.worst_gap_real_s, 0)} ms` + (v.fault ? `, FAULT: ${v.fault}` : ""));
    },
    hot(v) {
      $("hot-bar").style.width = `${Math.min(100, 100 * v.hot_s / v.hot_run_max_s)}%`;
      text("hot-time", `flame ${v.flame_lit ? "lit" : "out"}: ${fmt(v.hot_s, 0)} of ${fmt(v.hot_run_max_s, 0)} s since the last cool-down`);
      if (!state.coolWait) text("cool-down", v.cool_down_owed_s > 0 ? `${fmt(v.cool_down_owed_s, 0)} s owed` : "none owed");
    },
    wait(v) {
      $("wait-bar").style.width = `${v.total_s > 0 ? 100 * (1 - v.remaining_s / v.total_s) : 100}%`;
      text("wait", `${v.desc}: ${fmt(v.remaining_s, 1)} s left of ${fmt(v.total_s, 1)} s`);
      state.coolWait = v.desc.startsWith("cool") && v.remaining_s > 0;
      if (v.desc.startsWith("cool")) text("cool-down", state.coolWait ? `${fmt(v.remaining_s, 0)} s left` : "done");
    },
    step(v) { text("step", `${v.number}: ${v.name}`); },
    sitting(v) {
      text("sitting", `campaign ${v.campaign}: view ${v.view_index + 1} of ${v.views.length} (${v.view_angle_deg} deg); runs to record: ${v.runs.join(", ")}`);
    },
    forcing(v) {
      const channels = Object.entries(v);
      rows("forcing", channels.map(([c, s]) => [[c], [s.output ? "ON" : "off", s.output ? "bad" : "ok"], [fmt(s.freq_hz, 1), "num"], [fmt(s.amplitude_vpp, 3), "num"], [fmt(s.phase_deg, 1), "num"]]));
      const on = channels.find(([, s]) => s.output && s.freq_hz);
      state.forcingHz = on ? on[1].freq_hz : null;
    },
    tuning(records) {
      if (!records.length) return;
      const last = records[records.length - 1];
      text("a-plus", fmt(last.a_plus_pa, 1));
      text("a-minus", fmt(last.a_minus_pa, 1));
      text("spin-ratio", fmt(last.spin_ratio, 3));
      text("target-sr", fmt(last.target_sr, 3));
      text("nodal-angle", fmt(last.nodal_angle_deg, 1));
      text("tuning-record", `${last.index} (${last.kind}) of ${records.length}`);
      const x = records.map((r) => r.index);
      plot("tuning", "plot-tuning", {
        height: 180, scales: { x: { time: false }, y: { range: [-1, 1] } },
        series: [{ label: "record" }, { label: "spin ratio", stroke: COLOURS[0], width: 2, points: { show: true } },
                 { label: "target", stroke: "#888", dash: [6, 4] }],
      }, [x, records.map((r) => r.spin_ratio), records.map((r) => r.target_sr)]);
    },
    pressure(v) {
      const series = [{ label: "ms" }, ...v.sensors.map((s, i) => ({ label: s, stroke: COLOURS[i % COLOURS.length] }))];
      plot("traces", "plot-traces", { title: "pressure, Pa", scales: { x: { time: false } }, series }, [v.time_ms, ...v.traces_pa]);
      plot("spectrum", "plot-spectrum", {
        title: "amplitude spectrum, Pa (dashed: forcing)", scales: { x: { time: false } }, series: [{ label: "Hz" }, ...series.slice(1)],
        hooks: { draw: [(u) => {
          if (state.forcingHz === null) return;
          const x = u.valToPos(state.forcingHz, "x", true), ctx = u.ctx;
          ctx.save(); ctx.setLineDash([6, 4]); ctx.strokeStyle = "#444"; ctx.beginPath();
          ctx.moveTo(x, u.bbox.top); ctx.lineTo(x, u.bbox.top + u.bbox.height); ctx.stroke(); ctx.restore();
        }] },
      }, [v.freq_hz, ...v.spectrum_pa]);
    },
    frame(v) {
      $("frame").src = `data:image/png;base64,${v.png}`;
      text("frame-info", `last downloaded frame of the ${v.run} run (${v.done} of ${v.total}), ${v.shape[1]}×${v.shape[0]} px`);
      const centres = v.hist_counts.map((_, i) => (v.hist_edges[i] + v.hist_edges[i + 1]) / 2);
      plot("histogram", "plot-histogram", {
        title: "histogram of the frame's counts (log)", height: 220, scales: { x: { time: false }, y: { distr: 3 } },
        axes: [{}, { size: 70 }],
        series: [{ label: "counts" }, { label: "pixels", stroke: COLOURS[0], fill: "#1f77b433", paths: uPlot.paths.bars({ size: [0.9] }) }],
      }, [centres, v.hist_counts.map((c) => Math.max(c, 0.5))]);
    },
    stop(v) { text("stop-state", `safe stop requested: ${v.reason}`, "bad"); $("safe-stop").disabled = true; },
  };

  function connect() {
    const scheme = location.protocol === "https:" ? "wss" : "ws";
    const ws = new WebSocket(`${scheme}://${location.host}/ws?token=${encodeURIComponent(token)}`);
    ws.onopen = () => text("connection", "live", "ok");
    ws.onclose = () => { text("connection", "disconnected: retrying", "bad"); setTimeout(connect, 1000); };
    ws.onmessage = (event) => {
      const message = JSON.parse(event.data);
      state.serverNow = message.now;
      state.clientAt = Date.now();
      for (const [topic, { stamp, value }] of Object.entries(message.topics)) {
        state.stamps[topic] = stamp;
        if (show[topic]) {
          try { show[topic](value); } catch (err) { console.error(topic, err); }
        }
      }
      text("updated", `updated ${new Date(message.now * 1000).toLocaleTimeString()}`);
      text("flows-age", age("mfc"));
      text("pressure-age", age("pressure"));
    };
  }

  $("safe-stop").addEventListener("click", async () => {
    if (!window.confirm("SAFE STOP: fuel off first, air on to purge, the run closed as aborted (as a first Ctrl-C). Stop now?")) return;
    $("safe-stop").disabled = true;
    const reply = await fetch("/stop", { method: "POST", headers: { "X-Live-Token": token } });
    const body = await reply.json().catch(() => ({}));
    text("stop-state", reply.ok ? `safe stop requested: ${body.reason}` : "nothing to stop", reply.ok ? "bad" : "idle");
    if (!reply.ok) $("safe-stop").disabled = false;
  });
  connect();
})();
