"""The job service's settings (services.jobs.settings.JobSettings): variables, then flags; secrets from
files; what `etamp coordinator` and `etamp db` read (the HTTP side is api.settings.Settings')."""

from __future__ import annotations

import pytest

from services.jobs.settings import JobSettings, SettingsError


def test_variables_then_flags_and_only_the_job_side():
    s = JobSettings.load({"ETAMP_LEASE_S": "4", "ETAMP_PACKAGES": "a.b, c", "ETAMP_PORT": "x"}, max_running=2)
    assert s.lease_s == 4 and s.max_running == 2 and s.packages == ("a.b", "c")
    assert not hasattr(s, "port"), "the HTTP settings are the API's"
    with pytest.raises(SettingsError, match=r"--lease-s=0\.1"):
        JobSettings.load({}, lease_s=0.1)
    with pytest.raises(SettingsError, match="unknown setting 'token_file'"):
        JobSettings.load({}, token_file="t")


def test_the_database_password_comes_from_one_place(tmp_path):
    secret = tmp_path / "pw"
    secret.write_text("s3cret\n")
    s = JobSettings.load({"ETAMP_DB": "postgresql://etamp@db/etamp"}, db_password_file=secret)
    assert s.db_secret == "s3cret" and s.shared_store and "s3cret" not in repr(s)
    with pytest.raises(SettingsError, match="both ETAMP_DB_PASSWORD and ETAMP_DB_PASSWORD_FILE are set"):
        JobSettings.load({"ETAMP_DB_PASSWORD": "a", "ETAMP_DB_PASSWORD_FILE": str(secret)})
    (tmp_path / "empty").write_text("")
    with pytest.raises(SettingsError, match="is empty"):
        JobSettings.load({}, db_password_file=tmp_path / "empty")
    with pytest.raises(SettingsError, match=r"ETAMP_DB='postgresql://u:\*\*\*@h/'"):
        JobSettings.load({"ETAMP_DB": "postgresql://u:pw@h/"})
