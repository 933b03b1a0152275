"""The live view of a run: ``balancebot viz``, a Foxglove WebSocket server and a web console.

Pure parts (no Zenoh, no sockets), shared with the controller's telemetry log: :mod:`.topics`
(topic and schema names), :mod:`.scene` (the arena and the plan as ``foxglove.SceneUpdate``),
:mod:`.frames` (telemetry as transforms, poses and log lines) and :mod:`.stream` (what to send
on which topic when a plan or a telemetry message comes). The process: :mod:`.edge` (its Zenoh
side), :mod:`.foxglove_out` (the WebSocket server), :mod:`.console` (the web console's HTTP
server), :mod:`.access` (tokens, the token gate) and :mod:`.viewer` (all of them together).
"""
