"""Recording (MCAP), replay and the live Foxglove view of one robot's topics.

* :mod:`components.recording.channels`: the channels a recording and the live bridge carry
  (one JSON channel per topic, with a JSON Schema generated from the contract's schemas, and the
  Foxglove views derived from them), in one place for both.
* :mod:`components.recording.mcap_file`: the streaming MCAP recorder and the reader.
* :mod:`components.recording.replay`: ``ddr-replay``.
* :mod:`components.recording.live`: ``ddr-foxglove``, the live WebSocket bridge.
"""
