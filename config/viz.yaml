# The live view in Foxglove (dmp_hfpc_viz foxglove): a Foxglove WebSocket server fed
# from the graph.  Open the Foxglove app, "Open connection", ws://localhost:8765, and
# import config/foxglove_layout.json as the layout.
live_view:
  ros__parameters:
    # Where the WebSocket server listens; 0.0.0.0 to reach it from another machine.
    host: 127.0.0.1
    port: 8765
    # Joint states and controller states shown per second of their stamps (sim time
    # in simulation), at most: the view shows the same frames however loaded the CPU.
    rate: 30.0
    # Length of the force arrows (m per N).
    force_scale: 0.01
    # Also record the view's channels into this MCAP file (must not exist); "" records nothing.
    mcap_path: ""
