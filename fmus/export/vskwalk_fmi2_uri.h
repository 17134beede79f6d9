/*
 * The path of an FMU's resource folder from the URI a host passes to fmi2Instantiate, for
 * both the export library (vskwalk_fmi2.c) and its loader (vskwalk_fmi2_loader.c).
 */
#ifndef VSKWALK_FMI2_URI_H
#define VSKWALK_FMI2_URI_H

#include <ctype.h>
#include <stdlib.h>
#include <string.h>

/* "file:///a%20b/resources" -> "/a b/resources" (RFC 8089; also "file:/..." and
 * "file://localhost/..."); a plain path is returned as it is. Caller frees. */
static char *path_from_uri(const char *uri)
{
    const char *p = uri;
    if (strncmp(p, "file://localhost/", 17) == 0)
        p += 16;
    else if (strncmp(p, "file:///", 8) == 0)
        p += 7;
    else if (strncmp(p, "file:/", 6) == 0)
        p += 5;
    char *path = malloc(strlen(p) + 1), *q = path;
    if (path == NULL)
        return NULL;
    for (; *p; p++) {
        if (p[0] == '%' && isxdigit((unsigned char)p[1]) && isxdigit((unsigned char)p[2])) {
            char hex[3] = {p[1], p[2], 0};
            *q++ = (char)strtol(hex, NULL, 16);
            p += 2;
            continue;
        }
        *q++ = *p;
    }
    *q = 0;
    size_t len = strlen(path);
    while (len > 1 && path[len - 1] == '/')
        path[--len] = 0;
    return path;
}

#endif
