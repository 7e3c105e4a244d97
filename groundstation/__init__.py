"""The operator's side: offline planning, plan distribution, monitoring, reports."""
