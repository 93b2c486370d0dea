"""One way to check JSON data against a declared shape (etasl.schema on msgspec), with messages that
name the place, the field and what is valid: settings, model files and spec documents all use it."""

import json
from typing import Annotated, Literal

import msgspec
import pytest

from etasl.errors import SpecError
from etasl.schema import convert
from etasl.service.settings import ContextSettings
from etasl.network.errors import ProtocolError


class Limit(msgspec.Struct, forbid_unknown_fields=True):
    value: float = 1.0
    kind: Literal["soft", "hard"] = "soft"


class Settings(msgspec.Struct, forbid_unknown_fields=True):
    rate: Annotated[float, msgspec.Meta(ge=0.1, le=1000)] = 100.0
    count: Annotated[int, msgspec.Meta(ge=1)] = 1
    limits: dict[str, Limit] = {}
    names: list[str] = []
    label: str | None = None

    def __post_init__(self):
        if self.label == "x":
            raise ValueError("label = 'x': a label of one letter is reserved")


@pytest.mark.parametrize("data, message", [
    ({"rtae": 5}, "settings: unknown field 'rtae'; did you mean 'rate'? valid fields: rate, count, limits, names, "
                  "label"),
    ({"rate": 5000}, "settings.rate = 5000: valid 0.1 .. 1000"),
    ({"rate": "fast"}, "settings.rate = 'fast': expected a number"),
    ({"count": 0}, "settings.count = 0: expected an integer >= 1"),
    ({"count": True}, "settings.count = True: expected an integer"),
    ({"names": ["a", 2]}, "settings.names[1] = 2: expected a string"),
    ({"label": 3}, "settings.label = 3: expected a string or null"),
    ({"limits": {"arm": {}, "leg": {"kind": "stiff"}}}, "settings.limits.leg.kind = 'stiff'; valid: soft, hard"),
    ({"limits": {"a b": {"valeu": 1}}}, "settings.limits['a b']: unknown field 'valeu'; did you mean 'value'?"),
    ({"label": "x"}, "settings.label = 'x': a label of one letter is reserved"),
    ([1, 2], "settings: expected an object"),
])
def test_a_message_names_the_place_the_field_and_what_is_valid(data, message):
    with pytest.raises(SpecError) as error:
        convert(data, Settings, "settings")
    assert str(error.value).startswith(message), str(error.value)


def test_the_place_of_a_file_is_followed_by_a_colon_and_the_error_class_is_the_callers():
    with pytest.raises(ProtocolError, match=r"^task.json: rate = 5000: valid 0.1 .. 1000$"):
        convert({"rate": 5000}, Settings, "task.json", ProtocolError, sep=": ")
    assert convert({"rate": 5}, Settings, "settings").rate == 5.0


def test_context_settings_are_a_shape_and_round_trip_through_json():
    settings = ContextSettings.from_json({"rate": 250, "driver": "simulated", "params": {"speed": 1},
                                          "input_limits": {"*": {"value": 2}}})
    assert settings.rate == 250.0 and settings.params == {"speed": 1.0} and settings.input_limits["*"].value == 2.0
    assert ContextSettings.from_json(json.loads(json.dumps(settings.to_json()))) == settings
    with pytest.raises(ProtocolError, match=r"^settings.driver: unknown field 'kidn'; did you mean 'kind'\?"):
        ContextSettings.from_json({"driver": {"kidn": "zenoh"}})
    with pytest.raises(ProtocolError, match=r"^settings.params.speed = nan: expected a finite number"):
        ContextSettings.from_json({"params": {"speed": float("nan")}})
