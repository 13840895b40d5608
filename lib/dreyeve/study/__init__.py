"""How the study is run: profiles, the notebook runner, reports and the results page, the cache,
atomic writes, progress bars and the one parallel backend."""
