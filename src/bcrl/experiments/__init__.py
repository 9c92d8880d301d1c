"""The paper's figures as declarative specs (specs/*.toml) and the runner that trains them into
a run store."""
