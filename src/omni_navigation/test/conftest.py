pytest_plugins = ['omni_testing.pytest_plugin']
