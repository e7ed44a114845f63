/* The `btf` command: dispatches to one subcommand per file (cmd_*.c). */
#include "cli.h"

#include <stdio.h>
#include <string.h>

typedef struct btf_cli_command {
    const char *name;
    btf_cli_command_fn run;
    const char *summary;
} btf_cli_command;

static const btf_cli_command commands[] = {
    /* {"name", btf_cmd_name, "one-line summary"}, one row a subcommand */
    {"info", btf_cmd_info, "what a dataset holds: layout, views, lights, size, missing files"},
    {"fit", btf_cmd_fit, "fit a dataset into a material file (Lafortune + polynomial remap)"},
    {"eval", btf_cmd_eval, "score a material against its dataset (MAE, RMSE, PSNR)"},
    {"synth", btf_cmd_synth, "render a synthetic BTF (wool, stone, leather, metal, lafortune)"},
    {"bench", btf_cmd_bench, "fit speed against error, side by side with cminpack"},
    {"merge", btf_cmd_merge, "join material shards (btf fit --views) into one material file"},
    {"compress", btf_cmd_compress, "compress a material into codebooks and index maps (1:200)"},
};

static void print_help(FILE *out) {
    fprintf(out, "usage: btf COMMAND [OPTIONS]\n\n"
                 "btfkit " BTF_VERSION_STRING
                 ": compress measured BTFs with the Filip-Haindl reflectance model.\n\n"
                 "commands:\n");
    for (size_t i = 0; i < sizeof commands / sizeof commands[0]; i++)
        fprintf(out, "  %-8s %s\n", commands[i].name, commands[i].summary);
    fprintf(out, "\nRun 'btf COMMAND --help' for a command's options; 'btf [COMMAND] --version'\n"
                 "prints the version.\n\n"
                 "examples:\n"
                 "  btf synth --material wool --size 64 --out wool64\n"
                 "  btf fit wool64 -o wool64.exr\n"
                 "  btf eval wool64.exr wool64 --json\n\n"
                 "Exit codes: 0 success, 1 runtime error, 2 usage error.\n");
}

static int print_version(void) {
    printf("btf (btfkit) %s\n", BTF_VERSION_STRING);
    return BTF_EXIT_OK;
}

int main(int argc, char **argv) {
    if (argc < 2) {
        print_help(stderr);
        return BTF_EXIT_USAGE;
    }
    const char *name = argv[1];
    if (!strcmp(name, "--help") || !strcmp(name, "-h") || !strcmp(name, "help")) {
        print_help(stdout);
        return BTF_EXIT_OK;
    }
    if (!strcmp(name, "--version"))
        return print_version();
    for (size_t i = 0; i < sizeof commands / sizeof commands[0]; i++)
        if (!strcmp(name, commands[i].name)) {
            /* Only as the first argument: later, "--version" could be the
             * value of another option. */
            if (argc > 2 && !strcmp(argv[2], "--version"))
                return print_version();
            return commands[i].run(argc - 1, argv + 1);
        }
    fprintf(stderr, "btf: unknown command '%s'\n", name);
    print_help(stderr);
    return BTF_EXIT_USAGE;
}
