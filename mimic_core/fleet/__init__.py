"""Fleet analytics: an index of every frame of many logs, scenario tags, events and queries over them."""
