"""``daq info FILE``: what a recording holds (channels, counts, time span, runs, gaps, metadata)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from daq.recording.layout import McapLayout
from daq.recording.mcapfile import Damage, check_mcap_file
from daq.recording.reader import ALL_KINDS, iter_messages, open_recording_file
from daq.recording.schema_compat import schema_support
from daq.recording.segments import existing_segments
from daq.recording.sequence import declared_block_samples, gaps_in, malformed_blocks
from daq.wire import strict_json

__all__ = ["describe", "format_info"]

_LIST_METADATA = ("calibration", "alarm", "run_start", "run_end", "gap", "node_alive", "node_gone")


def _decode_json_values(d: dict[str, str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        if v[:1] in "[{":
            try:
                out[k] = strict_json.loads_bounded(v, f"metadata {k}")
                continue
            except strict_json.JsonInputError:
                pass
        out[k] = v
    return out


def _scan_messages(p: Path, decode: frozenset[str], damage: list[Damage], layout: McapLayout, buf: Any,
                   block_lengths: dict[tuple[str, str], list[int]] | None = None,
                   ) -> tuple[dict[tuple[str, str], list[tuple[int, float]]], dict[str, list[int]], dict[str, int],
                              dict[str, int]]:
    """Sequence numbers per (topic, run), log-time span, message count and sensor samples per topic, of one open file.

    ``block_lengths``, when given, receives every sensor block's sample count per (topic, run).
    """
    sequences: dict[tuple[str, str], list[tuple[int, float]]] = {}
    log_span: dict[str, list[int]] = {}
    counts: dict[str, int] = {}
    samples: dict[str, int] = {}
    for parsed, m, log_ns in iter_messages(p, decode, damage, layout, buf):
        topic = _topic(parsed)
        counts[topic] = counts.get(topic, 0) + 1
        if parsed.topic == "sensor" and m is not None:
            samples[topic] = samples.get(topic, 0) + len(m.values)
        span = log_span.setdefault(topic, [log_ns, log_ns])
        span[0], span[1] = min(span[0], log_ns), max(span[1], log_ns)
        if m is not None:
            sequences.setdefault((topic, m.run_id), []).append((int(m.sequence), log_ns / 1e9))
            if block_lengths is not None and parsed.topic == "sensor":
                block_lengths.setdefault((topic, m.run_id), []).append(len(m.values))
    return sequences, log_span, counts, samples


def _malformed_blocks(block_lengths: dict[tuple[str, str], list[int]], metadata: list[tuple[str, dict[str, str]]]
                      ) -> list[dict[str, Any]]:
    """Per (sensor topic, run): the blocks whose length is not the run's declared block size."""
    config = {d.get("run_id", ""): d.get("config_toml") for name, d in metadata if name == "run"}
    per_run: dict[str, list[int]] = {}
    for (_, run_id), lengths in block_lengths.items():
        per_run.setdefault(run_id, []).extend(lengths)
    out = []
    for (topic, run_id), lengths in sorted(block_lengths.items()):
        declared = declared_block_samples(config.get(run_id), per_run[run_id])
        bad = malformed_blocks(lengths, declared)
        if bad.any():
            values, counts = np.unique(np.asarray(lengths)[bad], return_counts=True)
            out.append({"topic": topic, "run_id": run_id, "declared_samples": declared, "count": int(bad.sum()),
                        "lengths": {str(int(v)): int(c) for v, c in zip(values, counts)}})
    return out


def _topic(parsed: Any) -> str:
    rest = f"/{parsed.name}" if parsed.name is not None else ""
    return f"vwt/{parsed.rig}/{parsed.topic}{rest}"


def describe(path: str | Path) -> dict[str, Any]:
    """Describe one MCAP recording file.

    Returns a JSON-ready dict: ``file``, ``bytes``, ``library``, the format (``schema_version``,
    ``schema_version_source``, ``recorder``, ``reader_schema_versions``, ``support``: full / unknown / newer,
    ``fully_supported``: see :mod:`daq.recording.schema_compat`), ``messages``, ``start_s``/``end_s``
    (log time = simulation time, s), ``channels`` (topic, schema, count, sequence range per run, and
    ``samples`` of each sensor channel: the samples its decoded blocks hold),
    ``runs`` (from the ``run`` metadata), ``malformed_blocks`` (sensor blocks whose length is not the run's
    declared block size, per topic and run: count, declared size, lengths seen), ``gaps`` (recomputed from
    the wire sequence numbers, per topic and run), ``recorder_gaps`` (the ``gap`` metadata the recorder wrote), ``events`` (calibration,
    alarm, run start/end metadata), ``summary`` (the recorder's ``recording_summary``), ``attachments``,
    ``segments`` (the other files of the same recording), ``summary_section`` (intact, or scanned),
    ``damage`` (every damaged stretch found and skipped, :class:`daq.recording.mcapfile.Damage`).

    Raises
    ------
    daq.recording.mcapfile.McapFileError
        Missing, garbage, or truncated file (then the message says to run ``daq recover``).
    """
    p = check_mcap_file(path)
    info: dict[str, Any] = {"file": str(p), "bytes": p.stat().st_size}
    damage: list[Damage] = []
    with open_recording_file(p) as (mm, layout):
        damage += layout.damage
        info["library"] = layout.library
        support = schema_support(layout)
        info.update(support.as_dict())
        stats = layout.statistics
        info["messages"] = stats.message_count if stats else None
        info["start_s"] = stats.message_start_time / 1e9 if stats and stats.message_count else None
        info["end_s"] = stats.message_end_time / 1e9 if stats and stats.message_count else None
        info["chunks"] = len(layout.chunks)
        info["summary_section"] = "intact" if layout.from_summary else "damaged or missing: the data section was scanned"
        metadata = [(m.name, dict(m.metadata)) for m in layout.metadata]
        info["attachments"] = list(layout.attachments)
        # a newer schema's messages are not decoded with this one; RunInfo carries no sequence
        decode = ALL_KINDS - {"run"} if support.status in ("full", "unknown") else frozenset()
        block_lengths: dict[tuple[str, str], list[int]] = {}
        sequences, log_span, counts, samples = _scan_messages(p, decode, damage, layout, mm, block_lengths)
    channel_list = []
    for cid, ch in sorted(layout.channels.items()):
        schema = layout.schemas.get(ch.schema_id)
        n = (dict(stats.channel_message_counts).get(cid, 0) if stats else counts.get(ch.topic, 0))
        channel_list.append({"topic": ch.topic, "schema": schema.name if schema else None,
                             "message_encoding": ch.message_encoding, "messages": n})
    if not layout.from_summary:
        info["messages"] = sum(counts.values())
        if log_span:
            info["start_s"] = min(s[0] for s in log_span.values()) / 1e9
            info["end_s"] = max(s[1] for s in log_span.values()) / 1e9
        known = {c["topic"] for c in channel_list}
        channel_list += [{"topic": t, "schema": None, "message_encoding": None, "messages": n}
                         for t, n in sorted(counts.items()) if t not in known]
    info["damage"] = [d.as_dict() for d in damage]
    channels = channel_list
    gaps = []
    seq_by_topic: dict[str, dict[str, Any]] = {}
    for (topic, run_id), pairs in sequences.items():
        seq = np.array([s for s, _ in pairs], dtype=np.int64)
        t = np.array([t for _, t in pairs])
        order = np.argsort(seq, kind="stable")
        s_sorted, t_sorted = seq[order], t[order]
        d = np.diff(s_sorted)
        gaps += [g.as_dict() for g in gaps_in(topic, run_id, s_sorted, t_sorted)]
        seq_by_topic.setdefault(topic, {})[run_id] = {
            "first_sequence": int(s_sorted[0]), "last_sequence": int(s_sorted[-1]),
            "duplicates": int(np.sum(d == 0)), "out_of_order": int(np.sum(np.diff(seq) < 0))}
    for ch in channels:
        ch["sequences"] = seq_by_topic.get(ch["topic"], {})
        span = log_span.get(ch["topic"])
        ch["start_s"], ch["end_s"] = (span[0] / 1e9, span[1] / 1e9) if span else (None, None)
        if ch["topic"] in samples:
            ch["samples"] = samples[ch["topic"]]
    info["channels"] = channels
    info["gaps"] = gaps

    runs, events, recorder_gaps = [], [], []
    others: dict[str, list[Any]] = {}
    for name, d in metadata:
        if name == "run":
            r = _decode_json_values(d)
            r.pop("config_toml", None)
            r["config_toml_bytes"] = len(d.get("config_toml", "").encode())
            runs.append(r)
        elif name == "gap":
            recorder_gaps.append(d)
        elif name in _LIST_METADATA:
            events.append({"name": name, **d})
        else:
            others.setdefault(name, []).append(_decode_json_values(d))
    info["runs"] = runs
    info["malformed_blocks"] = _malformed_blocks(block_lengths, metadata)
    info["recorder_gaps"] = recorder_gaps
    info["events"] = events
    info["summary"] = others.pop("recording_summary", [None])[-1]
    info["recording"] = others.pop("recording", [None])[0]
    info["other_metadata"] = others
    info["segments"] = [str(s) for s in existing_segments(p)]
    return info


def format_info(info: dict[str, Any]) -> str:
    """Human-readable text of :func:`describe`'s dict."""
    lines = [f"{info['file']}  ({info['bytes']} bytes, {info['messages']} messages, {info['chunks']} chunks)"]
    version = "unknown" if info["schema_version"] is None else f"v{info['schema_version']}"
    reads = ", ".join(f"v{v}" for v in info["reader_schema_versions"])
    verdict = {"full": "fully supported", "unknown": "no version recorded: read as the current schema",
               "newer": "NOT supported (newer schema: upgrade to read it)"}.get(info["support"], "NOT supported")
    lines.append(f"  format: wire schema {version} (from {info['schema_version_source']}), recorder "
                 f"{info['recorder'] or '-'}; this reader (schema {reads}): {verdict}")
    if info["start_s"] is not None:
        lines.append(f"  simulation time {info['start_s']:.3f} .. {info['end_s']:.3f} s")
    for r in info["runs"]:
        freqs = r.get("frequencies_hz") or []
        ftxt = ", ".join(f"{x:.2f}" for x in freqs[:6]) + (" ..." if len(freqs) > 6 else "")
        lines.append(f"  run {r.get('run_id')} of rig {r.get('rig')}: node {r.get('node')!r}, "
                     f"{r.get('n_modes')} modes [{ftxt}] Hz")
    lines.append("  channels:")
    for ch in info["channels"]:
        span = "" if ch["start_s"] is None else f"  t {ch['start_s']:.3f} .. {ch['end_s']:.3f} s"
        seqs = "; ".join(f"run {rid[:8]} seq {s['first_sequence']}..{s['last_sequence']}"
                         for rid, s in ch["sequences"].items())
        n = f"  {ch['samples']} samples" if "samples" in ch else ""
        lines.append(f"    {ch['topic']:<36} {ch['schema'] or '-':<26} {ch['messages']:>8} msgs{span}"
                     + (f"  ({seqs})" if seqs else "") + n)
    if info["gaps"]:
        lines.append(f"  GAPS: {len(info['gaps'])}")
        for g in info["gaps"][:20]:
            lines.append(f"    {g['topic']} run {g['run_id'][:8]}: {g['missing']} missing "
                         f"(seq {g['expected_sequence']}..{g['received_sequence'] - 1}) at t = {g['t_s']:.3f} s")
    else:
        lines.append("  gaps: none")
    bad = info.get("malformed_blocks", [])
    if bad:
        lines.append(f"  MALFORMED BLOCKS: {sum(b['count'] for b in bad)} (length not the run's declared block size; "
                     "kept out of the analysis)")
        for b in bad[:20]:
            lengths = ", ".join(f"{n} x {k} samples" for k, n in b["lengths"].items())
            lines.append(f"    {b['topic']} run {b['run_id'][:8]}: {b['count']} block(s), declared "
                         f"{b['declared_samples']}: {lengths}")
    else:
        lines.append("  malformed blocks: none")
    for e in info["events"]:
        lines.append(f"  {e['name']}: " + ", ".join(f"{k}={v}" for k, v in e.items() if k != "name"))
    if info["summary"]:
        lines.append(f"  end: {info['summary'].get('end_reason')}")
    else:
        lines.append("  end: no recording_summary (not written by daq record, or recovered)")
    if info["attachments"]:
        lines.append(f"  attachments: {', '.join(info['attachments'])}")
    for d in info.get("damage", []):
        lines.append(f"  DAMAGE: {Damage(**{'path' if k == 'file' else k: v for k, v in d.items()}).message()}")
    if len(info["segments"]) > 1:
        lines.append(f"  segments of this recording: {', '.join(info['segments'])}")
    return "\n".join(lines)
