// A shared library named like a plugin that exports no frmdem_plugin_entry:
// a scan must record it as a problem and carry on.
extern "C" __attribute__((visibility("default"))) int frmdem_not_a_plugin() { return 42; }
