# Demonstration recorder (dmp_hfpc_learning recorder).
recorder:
  ros__parameters:
    # Topics recorded when a start request names none. Types are discovered
    # from the graph; a topic that appears after start is picked up then.
    topics:
      - /joint_states
      - /ft_sensor/wrench
      - /ft_sensor/wrench_filtered
      - /sim/tool_pose
      - /hybrid_controller/state
      - /hybrid_controller/command
    # Bags named without a path go here (relative paths are from the node's cwd).
    output_dir: bags
    # Subscription history depth: at 1 kHz this is 1 s of slack before loss.
    queue_depth: 1000
    # How often to look for topics that were not advertised yet (s).
    discovery_period: 0.1
    # start answers once every recorded topic's publishers have matched the new
    # subscriptions and each of ready_topics (those a demonstration needs) has delivered
    # a message: a subscription sees its publisher before the publisher sees it, and
    # what is published in between is never received.  At most ready_timeout s (wall);
    # then the answer names what is still unmatched or silent.
    ready_topics:
      - /joint_states
      - /ft_sensor/wrench
    ready_timeout: 2.0
