"""Application layer: the main job, studies, report, figures, viewer and the command line."""
