"""Reading saved artifacts back: rollout replay and summaries (imports nothing heavy by itself)."""
