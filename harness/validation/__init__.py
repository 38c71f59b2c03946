"""`harness validate` as data: the plan (plan.py), its campaign (campaign.py), the lines it prints (text.py)."""
