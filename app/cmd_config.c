/* morphosurf config: print the configuration reference or the defaults,
 * or check a configuration file. */
#include <stdio.h>
#include <string.h>

#include "cli.h"
#include "config.h"

int cmd_config(int argc, char **argv)
{
    if (argc == 2 && !strcmp(argv[1], "--markdown")) {
        ms_config_write_markdown(stdout);
        return 0;
    }
    if (argc == 2 && !strcmp(argv[1], "--defaults")) {
        ms_config c;
        ms_config_defaults(&c);
        return ms_config_write_ini(stdout, &c) < 0 ? EXIT_IO : 0;
    }
    if (argc == 3 && !strcmp(argv[1], "--check")) {
        ms_config c;
        ms_err e;
        ms_config_defaults(&c);
        if (ms_config_load(&c, argv[2], &e) < 0 || ms_config_validate(&c, &e) < 0) {
            cli_error("%s", e.msg);
            return EXIT_USAGE;
        }
        return ms_config_write_ini(stdout, &c) < 0 ? EXIT_IO : 0;
    }
    if (argc == 2 && (!strcmp(argv[1], "--help") || !strcmp(argv[1], "-h"))) {
        printf("usage: morphosurf config --defaults | --markdown | --check FILE.ini\n"
               "  --defaults  print every key with its default as an INI file\n"
               "  --markdown  print the configuration reference (docs/config.md)\n"
               "  --check F   load and validate F, print the effective configuration\n");
        return 0;
    }
    cli_error("config: expected --defaults, --markdown or --check FILE (see morphosurf config --help)");
    return EXIT_USAGE;
}
