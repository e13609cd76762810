"""Parts of ``vtgrasp evaluate``: the results table, the report and its plots."""
