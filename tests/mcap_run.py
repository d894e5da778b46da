"""The outputs tests' run: the default scenario (GtsamVio, PAMPC, the down camera and the stereo
pair) for its first 2.6 s, started beside the pad so that the down camera sees tags while the
vehicle climbs, written with --mcap; and the MCAP file read back with the `mcap` reader
(protobuf messages decoded from the schemas in the file, JSON ones parsed)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

DURATION_S = 2.6
START = "[3.75,3.65]"


@dataclasses.dataclass
class McapMessage:
    log_time: int
    publish_time: int
    value: object            # the decoded protobuf message, or the parsed JSON


@dataclasses.dataclass
class McapFile:
    channels: dict           # topic -> (message encoding, schema name, schema encoding)
    messages: dict           # topic -> [McapMessage] in file order
    metadata: dict           # name -> {key: value}
    counts: dict             # topic -> count from the summary's statistics


@dataclasses.dataclass
class LandingStart:
    out: Path
    mcap: McapFile
    log: dict                # log.npz
    summary: dict
    scenario: object


def read_mcap(path) -> McapFile:
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory
    messages, decoders = {}, DecoderFactory()
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        channels = {c.topic: (c.message_encoding, summary.schemas[c.schema_id].name,
                              summary.schemas[c.schema_id].encoding)
                    for c in summary.channels.values()}
        counts = {summary.channels[i].topic: n
                  for i, n in summary.statistics.channel_message_counts.items()}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if channel.message_encoding == "json":
                value = json.loads(message.data)
            else:
                value = decoders.decoder_for(channel.message_encoding, schema)(message.data)
            messages.setdefault(channel.topic, []).append(
                McapMessage(message.log_time, message.publish_time, value))
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    return McapFile(channels, messages, metadata, counts)


def landing_start_run(out: Path) -> LandingStart:
    from vioquad_drake.cli import main
    from vioquad_drake.config.scenario import load_scenario
    code = main(["sim", "sim_landing", "--out", str(out), "--duration", str(DURATION_S),
                 "--set", f"vehicle.initial_position={START}", "--mcap", str(out / "run.mcap"),
                 "--quiet"])
    assert code == 0, f"vioquad sim exited with {code}"
    return LandingStart(out=out, mcap=read_mcap(out / "run.mcap"),
                        log=dict(np.load(out / "log.npz", allow_pickle=False)),
                        summary=json.loads((out / "summary.json").read_text()),
                        scenario=load_scenario(out / "scenario.yaml", []))
