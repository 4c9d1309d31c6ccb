"""The results stage: leaderboard tables from run directories (:mod:`.leaderboard`), their
statistics (:mod:`.stats`: IQM and stratified bootstrap intervals), figures (:mod:`.plots`),
regression checks against a stored table (:mod:`.compare`) and bringing stored results to a
protocol's current version (:mod:`.rescore`)."""
