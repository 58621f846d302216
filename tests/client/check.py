"""Drives a running ParkDiffusion server through the Python client that openapi-python-client
generates from openapi/openapi.json. Usage: check.py BASE_URL (the client package on sys.path)."""
import sys

from park_diffusion_api_client import Client
from park_diffusion_api_client.api.datasets import get_scene, list_datasets, list_scenes
from park_diffusion_api_client.api.health import health, ready
from park_diffusion_api_client.api.models import list_models
from park_diffusion_api_client.api.predict import predict_posted, predict_scene
from park_diffusion_api_client.models import (
    ApiError, PostedAgent, PostedScene, PostedState, PredictOptions, Prediction, Scene, ScenePage,
)

client = Client(base_url=sys.argv[1], raise_on_unexpected_status=True)


def check(condition, what):
    if not condition:
        raise SystemExit(f"client check failed: {what}")


check(health.sync(client=client).status == "ok", "health")
check(ready.sync(client=client).ready, "ready")
model = list_models.sync(client=client)[0]
check(model.parameters > 0, "model parameters")
dataset = list_datasets.sync(client=client)[0]
page = list_scenes.sync(dataset.name, client=client, limit=3)
check(isinstance(page, ScenePage) and len(page.scenes) == 3, "scene page")
scene = get_scene.sync(dataset.name, page.scenes[0].id, client=client)
check(isinstance(scene, Scene) and len(scene.agents) == page.scenes[0].agents, "scene")
prediction = predict_scene.sync(dataset.name, page.scenes[0].id, client=client, body=PredictOptions(modes=2))
check(isinstance(prediction, Prediction) and all(len(a.modes) == 2 for a in prediction.agents), "stored prediction")

ego = PostedAgent(agent_type="Car", id="ego", history=[PostedState(x=float(k), y=0.0) for k in range(dataset.history)])
walker = PostedAgent(agent_type="Pedestrian", history=[PostedState(x=8.0, y=2.0 + 0.5 * k) for k in range(3)])
posted = predict_posted.sync(client=client, body=PostedScene(agents=[ego, walker]))
check(isinstance(posted, Prediction) and [a.id for a in posted.agents] == ["ego", "1"], "posted prediction")
check(len(posted.agents[0].modes[0].points) == dataset.future, "posted trajectory length")

bad = predict_posted.sync(client=client, body=PostedScene(agents=[]))
check(isinstance(bad, ApiError) and bad.kind.value == "invalid_field" and "agents" in bad.message, "error shape")
missing = get_scene.sync(dataset.name, 10**9, client=client)
check(isinstance(missing, ApiError) and missing.kind.value == "not_found", "not found")
print("generated client: all checks passed")
