"""Views: the Foxglove live view and the reports' plots."""
from dmp_hfpc.viz.live_view import (CONSTRAINT_FRAME, RESEND_PERIOD, PLOT_SCHEMA, PLOT_SCHEMA_NAME,
    STRING_SCHEMA, ControllerView, LiveView, layout, main)
from dmp_hfpc.viz.report import (AXES, sample_period, load_log, pose_error_norm, plot_runs, metrics_table,
    plot_frame_path, plot_contact_sequence, plot_frame_forces, plot_robustness_map)

__all__ = [
    'CONSTRAINT_FRAME', 'RESEND_PERIOD', 'PLOT_SCHEMA', 'PLOT_SCHEMA_NAME', 'STRING_SCHEMA',
    'ControllerView', 'LiveView', 'layout', 'main', 'AXES', 'sample_period', 'load_log',
    'pose_error_norm', 'plot_runs', 'metrics_table', 'plot_frame_path', 'plot_contact_sequence',
    'plot_frame_forces', 'plot_robustness_map',
]
