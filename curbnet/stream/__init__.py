"""Live results for IoT: MQTT messages per frame, hazard events, a renewed curb map, MCAP logs.

    message     the JSON of PREFIX/curbs and PREFIX/events (schemas/*.json, versioned)
    publisher   MqttPublisher: bounded drop-oldest queue, reconnect with backoff, never blocks the detector
    events      the hazard state machine (pure `step`), one event per change
    curb_map    the run's curb lines in the world frame (GeoJSON) and their changes against a previous map
    mcap_log    McapSink: the run in Foxglove's schemas (foxglove-sdk)
    sink        StreamSink: what `curbnet stream` hands to detect_sequence
    subscriber, bench, realtime   a collecting subscriber, transport numbers, replay at sensor rate
"""
