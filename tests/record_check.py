#!/usr/bin/env python3
"""Checks a tamp recording with the official readers (used by tests/record.rs).

usage: record_check.py FILE.mcap OFFICIAL_SCHEMA.json [OFFICIAL_SCHEMA.json ...]

Reads every message with Python's `mcap` package (the seeking reader, which uses the
summary, and the non-seeking reader, which scans the file; both check the chunk CRCs, the
latter the data section's CRC as well), checks the summary section's CRC, checks that every
embedded schema named like one of the official files (foxglove.SceneUpdate,
foxglove.FrameTransforms: by their titles) is that official document, and validates every
message against its channel's JSON schema (`jsonschema`). Exit 0: valid; 1: invalid; 77:
packages missing.
"""
import json
import struct
import sys
import zlib
from collections import Counter

try:
    import jsonschema
    from mcap.reader import make_reader, NonSeekingReader
except ImportError as e:  # pragma: no cover
    print(f"SKIP: python packages missing ({e}); pip install mcap jsonschema")
    sys.exit(77)


def strict(schema):
    """A copy where every object with declared properties allows no others (catches typos:
    the official schemas accept unknown fields, which Foxglove would silently ignore)."""
    if isinstance(schema, dict):
        out = {k: strict(v) for k, v in schema.items()}
        if "properties" in out and "additionalProperties" not in out:
            out["additionalProperties"] = False
        return out
    if isinstance(schema, list):
        return [strict(v) for v in schema]
    return schema


def main():
    path = sys.argv[1]
    official = {}
    for p in sys.argv[2:]:
        doc = json.load(open(p))
        official[doc["title"]] = doc
    counts = Counter()
    validators = {}
    foxglove_checked = Counter()
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None, "no summary section"
        for schema, channel, message in reader.iter_messages():
            counts[channel.topic] += 1
            assert schema.encoding == "jsonschema", (channel.topic, schema.encoding)
            assert channel.message_encoding == "json", channel.topic
            if schema.id not in validators:
                s = json.loads(schema.data)
                if schema.name.startswith("foxglove."):
                    assert schema.name in official, f"no official document given for {schema.name}"
                    assert s == official[schema.name], f"embedded {schema.name} differs from the official one"
                cls = jsonschema.validators.validator_for(s)
                cls.check_schema(s)
                validators[schema.id] = (cls(s), cls(strict(s)))
            doc = json.loads(message.data)
            for v in validators[schema.id]:
                errors = sorted(v.iter_errors(doc), key=lambda e: list(e.path))
                if errors:
                    break
            if errors:
                print(f"INVALID {channel.topic} at {message.log_time}: {errors[0].message} "
                      f"at {list(errors[0].path)}")
                sys.exit(1)
            if schema.name.startswith("foxglove."):
                foxglove_checked[schema.name] += 1
        stats = summary.statistics
        assert stats.message_count == sum(counts.values()), (stats.message_count, counts)
    with open(path, "rb") as f:
        n = sum(1 for _ in NonSeekingReader(f, validate_crcs=True).iter_messages())
    assert n == sum(counts.values()), (n, counts)
    data = open(path, "rb").read()
    # The footer (opcode, length, summary start, summary offset start, summary CRC) and magic.
    footer = data[-8 - 29:-8]
    assert footer[0] == 0x02, "footer"
    summary_start, _, summary_crc = struct.unpack_from("<QQI", footer, 9)
    if summary_crc != 0:
        assert zlib.crc32(data[summary_start:-8 - 4]) == summary_crc, "summary CRC"
    valid = ", ".join(f"{n} {name}" for name, n in sorted(foxglove_checked.items()))
    print(f"OK {sum(counts.values())} messages ({valid} valid), "
          f"topics {dict(sorted(counts.items()))}")


if __name__ == "__main__":
    main()
