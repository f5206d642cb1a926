# MLflow: a local file store in the run directory unless tracking_uri names a server
# (mlflow ui --backend-store-uri <run dir>/mlruns). The project's name is the experiment.
name: mlflow
project: ur10rl
tracking_uri: null
