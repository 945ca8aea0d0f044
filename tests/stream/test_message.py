"""The JSON messages against their schemas (schemas/*.json): valid, versioned, tolerant of extras."""
from __future__ import annotations

import json

import jsonschema
import numpy as np
import pytest

from curbnet.stream.message import (CURBS_SCHEMA, EVENTS_SCHEMA, VERSION, curb_message, encode, event_message,
                                    load_schema)


@pytest.fixture(scope="module")
def validators():
    out = {}
    for name in (CURBS_SCHEMA, EVENTS_SCHEMA):
        schema = load_schema(name)
        jsonschema.Draft202012Validator.check_schema(schema)
        out[name] = jsonschema.Draft202012Validator(schema)
    return out


def test_curbs_message_of_every_simulated_frame_is_valid(sim_run, validators):
    _, results = sim_run
    for i, (scan, r) in enumerate(results):
        msg = json.loads(encode(curb_message(i, scan, r)))            # through JSON: no NaN can hide
        validators[CURBS_SCHEMA].validate(msg)
        assert msg["version"] == VERSION and msg["frame"] == i and msg["name"] == scan.name
        assert msg["tracking"] == r.tracking
        for side in ("left", "right"):
            got, fit, tracked = msg[side], getattr(r, side), getattr(r, f"{side}_tracked")
            assert (got["fit"] is None) == (not np.isfinite(fit).all())
            if got["fit"] is not None:
                assert np.allclose(got["fit"], fit)
                assert np.allclose(got["support"], getattr(r, f"{side}_support"))
            assert (got["tracked"] is None) == (not np.isfinite(tracked).all())
            assert (got["cov"] is None) == (got["tracked"] is None)
            if got["cov"] is not None:
                assert np.allclose(got["cov"], getattr(r, f"{side}_cov"))
            assert got["confidence"] == pytest.approx(getattr(r, f"{side}_conf"), abs=1e-4)
        assert len(msg["segments"]) == len(r.segments)
        for got, seg in zip(msg["segments"], r.segments):
            assert np.allclose(got["points"], seg, atol=1e-3)
        assert msg["ms"]["total"] == pytest.approx(sum(r.timings.values()), abs=0.01)
        assert msg["counts"]["curb_points"] == int(r.curb.sum())
    assert any(r.segments for _, r in results)                         # the intersection's cross street
    states = {json.loads(encode(curb_message(0, s, r)))["tracking"] for s, r in results}
    assert "paused" in states                                          # frames with null tracks were checked too


def test_optional_fields_are_tolerated_and_required_ones_enforced(sim_run, validators):
    scan, r = sim_run[1][0]
    msg = json.loads(encode(curb_message(0, scan, r, segments=[{"points": [[0, 1], [2, 3]]}])))
    msg["left"]["confidence"] = 0.8
    msg["right"]["something_new"] = {"a": 1}                           # a later producer's field
    validators[CURBS_SCHEMA].validate(msg)
    del msg["left"]["support"]
    with pytest.raises(jsonschema.ValidationError):
        validators[CURBS_SCHEMA].validate(msg)
    msg = json.loads(encode(curb_message(0, scan, r)))
    msg["version"] = 2
    with pytest.raises(jsonschema.ValidationError):
        validators[CURBS_SCHEMA].validate(msg)


def test_event_messages_are_valid(validators):
    for kind, side, detail in (("curb_lost", "left", {}), ("intersection_ahead", None, {}),
                               ("curb_near", "right", {"gap_m": 0.31}),
                               ("map_change", "left", {"kind": "new", "side": "left", "length_m": 4.2, "max_offset_m": 1.1,
                                                       "start": [1.0, 2.0], "end": [3.0, 4.0]})):
        validators[EVENTS_SCHEMA].validate(json.loads(encode(event_message(kind, 3, "003", 0.3, side, detail))))
    with pytest.raises(jsonschema.ValidationError):
        validators[EVENTS_SCHEMA].validate(event_message("curb_lost", 3, "003", 0.3, "middle"))


def test_encode_refuses_nan():
    with pytest.raises(ValueError):
        encode({"x": float("nan")})
